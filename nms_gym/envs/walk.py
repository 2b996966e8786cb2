"""``nms_gym/Walk-v0``: the bilateral CPG walker on the free gait2de body, the agent as its upper controller.

The classes only turn the walking kwargs into the task's parameters and the engine's pushes, and carry the
Gymnasium-style documentation, whose tables are generated from the task's own (``nms_gym.tasks.walk``); everything
else is the generic adapters of :mod:`nms_gym.envs.adapters` over the engine and the task.
"""

from __future__ import annotations

import math
from typing import Any

from ..engine import RandomPushes
from ..neural.command import COMMAND
from ..tasks import COMMAND_MODES, markdown_info_table, markdown_observation_table
from ..tasks.walk import EPISODE_METRIC_NAMES, INFOS, REWARD_TERMS, TERMINATIONS, WalkParams, walk_observations
from .adapters import NmsEnv, NmsVectorEnv
from .hip_swing import indented

__all__ = ["WalkEnv", "WalkVectorEnv"]

_WALK_KWARGS = ("command_mode", "aid", "target_speed", "speed_change_probability", "push_force_n",
                "push_interval_s")  # fmt: skip


def _number(name: str, v: Any, low: float | None = None, high: float | None = None, positive: bool = False) -> float:
    ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
    if not ok or (low is not None and v < low) or (high is not None and v > high) or (positive and v <= 0):
        rng = f"in [{low:g}, {high:g}]" if low is not None and high is not None else ("> 0" if positive else "")
        raise ValueError(f"{name}: expected a finite number {rng}, got {v!r}")
    return float(v)


def walk_task_params(task: dict | None, command_mode: str | None, aid: float | None, target_speed: Any,
                     speed_change_probability: float | None) -> dict | None:  # fmt: skip
    """The walking kwargs as overrides of the task's parameters (checked here, so that errors name the kwarg)."""
    params = dict(task or {})
    if command_mode is not None:
        if command_mode not in COMMAND_MODES:
            raise ValueError(f"command_mode: expected one of {list(COMMAND_MODES)}, got {command_mode!r}")
        params["command_mode"] = command_mode
    if aid is not None:
        params["aid"] = _number("aid", aid, 0.0, 1.0)
    if target_speed is not None:
        if isinstance(target_speed, list | tuple):
            if len(target_speed) != 2:
                raise ValueError(f"target_speed: expected a speed (m/s) or [low, high], got {target_speed!r}")
            lo, hi = (_number("target_speed", v, positive=True) for v in target_speed)
            if lo > hi:
                raise ValueError(f"target_speed: expected [low, high] with low <= high, got {target_speed!r}")
        else:
            lo = hi = _number("target_speed", target_speed, positive=True)
        params["target_speed_range"] = [lo, hi]
    if speed_change_probability is not None:
        params["speed_change_probability"] = _number("speed_change_probability", speed_change_probability, 0.0, 1.0)
    return params or None


def walk_pushes(push_force_n: float | None, push_interval_s: float | None) -> RandomPushes | None:
    """The random-push kwargs as the engine's perturbation (None: off)."""
    if push_force_n is None or push_force_n == 0:
        if push_interval_s is not None and push_force_n is None:
            raise ValueError("push_interval_s: given without push_force_n (pushes are off)")
        return None
    _number("push_force_n", push_force_n, positive=True)
    return RandomPushes(float(push_force_n), 4.0 if push_interval_s is None else push_interval_s)


class WalkEnv(NmsEnv):
    """(docstring generated below from the task's tables)"""

    task_name = "walk"
    render_follow = True

    def __init__(self, command_mode: str | None = None, aid: float | None = None, target_speed: Any = None,
                 speed_change_probability: float | None = None, push_force_n: float | None = None,
                 push_interval_s: float | None = None, task: dict | None = None, **kwargs: Any):  # fmt: skip
        super().__init__(task=walk_task_params(task, command_mode, aid, target_speed, speed_change_probability),
                         pushes=walk_pushes(push_force_n, push_interval_s), **kwargs)  # fmt: skip


class WalkVectorEnv(NmsVectorEnv):
    """``num_envs`` ``nms_gym/Walk-v0`` environments stepped in one call of the shared compiled engine
    (:class:`WalkEnv`'s documentation applies to each; the vector conventions are
    :class:`~nms_gym.envs.adapters.NmsVectorEnv`'s). ``reset(options={"aid": a})`` takes one level or one per
    sub-env (of those the reset selects)."""

    task_name = "walk"

    def __init__(self, num_envs: int = 1, command_mode: str | None = None, aid: float | None = None,
                 target_speed: Any = None, speed_change_probability: float | None = None,
                 push_force_n: float | None = None, push_interval_s: float | None = None, task: dict | None = None,
                 **kwargs: Any):  # fmt: skip
        super().__init__(num_envs, task=walk_task_params(task, command_mode, aid, target_speed,
                                                         speed_change_probability),
                         pushes=walk_pushes(push_force_n, push_interval_s), **kwargs)  # fmt: skip


def _action_table() -> str:
    lines = ["    | index | action | unit | value at -1 | value at +1 |", "    |---|---|---|---|---|"]
    lines += [f"    | {k} | {f.symbol}: {f.meaning} | {f.unit} | {f.low:g} | {f.high:g} |"
              for k, f in enumerate(COMMAND)]  # fmt: skip
    return "\n".join(lines)


def _doc() -> str:
    p = WalkParams.default()
    cpgs = ("R_hip", "R_knee", "R_ankle", "L_hip", "L_knee", "L_ankle")
    obs = walk_observations(cpgs, tuple(f.name for f in COMMAND))
    table = indented(markdown_observation_table(obs))
    info_table = indented(markdown_info_table(obs, INFOS))
    terms = ", ".join(f"``{t}``" for t in REWARD_TERMS)
    ends = ", ".join(f"``{t}``" for t in TERMINATIONS)
    metrics = ", ".join(f"``clinical_{m}``" for m in EPISODE_METRIC_NAMES)
    return f"""Walking driven by central pattern generators, with the agent as the upper (basal-ganglia/MLR) controller.

    ## Description
    The seed paper's purpose, bilateral CPG walking: six Rowat–Selverston CPGs, one per joint of both legs
    (``nms_gym/loop/walk.toml``: coupling synapses between the rhythm generators, foot-load sensors into the
    motoneurons and rhythm generators, articular sensory neurons), excite the 16 muscles of van den Bogert's free
    gait2de body (9 DOF, 75 kg, heel and toe contact with the ground), integrated with the neurons in one ROS2 scheme
    (1 ms substeps). An equilibrium aid (``nms_gym.body.aid``: trunk-pitch stabiliser, harness spring, horizontal
    guidance towards 1.1 m/s) acts at a level ``aid`` in [0, 1] per episode. Each control step (20 ms) the agent sets
    the descending commands of the CPGs and must walk at a target speed, staying up, with little muscle effort and
    needing as little of the aid as it can. Under the constant neutral command the walker walks 60 s at aid 1
    (1.14 m/s) and down to aid 0.35; without the aid it falls within a second.

    ## Action Space
    ``Box(-1, 1, (4·G,), float32)``: G command groups of the four fields below (``command_mode``: ``"shared"`` G = 1,
    every CPG gets the same command; ``"per_leg"`` G = 2, R then L; ``"per_joint"`` G = 6 in the table order R hip,
    knee, ankle, L hip, knee, ankle), each mapped affinely (and clipped) to its physical value, held for the control
    step; the physical values are in ``info["command"]`` (after impairments: ``info["effective_command"]``):

{_action_table()}

    The walker's neutral command (i_inj 0, σs 10.76, α_MLR 1, θ_MLR 0) is action ``[0, -0.4989, 0, 0]`` per group.

    ## Observation Space
    ``Box(low, high, (46 + 4·G,), float32)`` with finite bounds; each entry a physical quantity divided by a fixed
    scale and clipped (generated from ``nms_gym.tasks.walk.walk_observations``; shared mode shown, the last four
    entries are one per action entry):

{table}

    ``info`` (physical units) holds, besides ``time``, ``command``, ``effective_command`` and the reward terms:

{info_table}

    ## Rewards
    The sum, in this order, of {terms} (weights from ``nms_gym/tasks/walk.toml`` or ``task=``; each in ``info``):
    ``-w_speed·min(|v_est − v*|/v*, 1)`` ({p.w_speed:g}; ``v_est`` the hip's forward speed averaged over
    ``speed_tau`` = {p.speed_tau:g} s), ``+w_alive`` ({p.w_alive:g}) per step up, ``-w_effort·mean(u²)`` over the 16
    muscles ({p.w_effort:g}), ``-w_aid_work·max(P_aid, 0)/(m g · 1 m/s)`` ({p.w_aid_work:g}; the aid's positive
    power), ``-w_aid_force·(|F_x| + |F_y| + |M_θ|/1 m)/(m g)`` ({p.w_aid_force:g}; the aid's force, its impulse per
    second), ``-w_smooth·mean((a_t − a_(t−1))²)/4`` ({p.w_smooth:g}).

    ## Starting State
    result21's first node (right heel strike at 1.1 m/s: hip, trunk and joint angles and speeds), muscles in
    isometric equilibrium at zero activation, the CPGs at rest with phase-setting start pulses (right leg in stance,
    left in swing); ``initial_noise`` rad of uniform noise on the six joint angles ({p.initial_noise:g} by
    default). The target speed
    is drawn from ``target_speed`` (a speed or [low, high]); with probability ``speed_change_probability`` it is
    redrawn once at a time in [{p.speed_change_time_range[0]:g}, {p.speed_change_time_range[1]:g}] s. All randomness
    comes from ``reset(seed=...)``; ``reset(options={{"aid": a}})`` sets the aid's level for this and the following
    episodes (a curriculum).

    ## Episode End
    ``terminated`` on a fall, with ``info["termination"]`` naming its physical event: {ends} (trunk pitch beyond
    +{p.pitch_backward_limit:g} / {p.pitch_forward_limit:g} rad, hip below {p.min_hip_height:g} m, a knee, ankle, hip
    or the trunk's centre of mass on the ground, the speed estimate outside [{p.min_speed:g}, {p.max_speed:g}] m/s;
    the muscle-domain exit, a CE length at or below zero, only when none of these has happened, and then
    ``info["failure"]`` gives the body's state), or ``"numerical_failure"``. ``truncated`` by the registration's
    ``max_episode_steps`` (1000 steps = 20 s). The last info of every episode holds its clinical gait metrics after
    {p.metrics_settle_s:g} s: {metrics}.

    ## Arguments
    | argument | default | meaning |
    |---|---|---|
    | ``command_mode`` | ``"shared"`` | one command for all six CPGs, ``"per_leg"`` or ``"per_joint"`` |
    | ``aid`` | {p.aid:g} | the equilibrium aid's level in [0, 1] (1 = ``walk.toml``'s ``[aid]`` table; 0 = none) |
    | ``target_speed`` | {p.target_speed_range[0]:g} | m/s: a speed, or ``[low, high]`` drawn per episode |
    | ``speed_change_probability`` | {p.speed_change_probability:g} | probability of one target change mid-episode |
    | ``push_force_n`` | None | random horizontal trunk pushes of this force (N) for 0.1 s (an impulse); None = off |
    | ``push_interval_s`` | 4 | mean time between pushes (s), each interval uniform in [0.5, 1.5] × it |
    | ``task`` | None | overrides of ``nms_gym/tasks/walk.toml``, e.g. ``{{"w_effort": 0.0, "network": "my.toml"}}`` |
    | ``control_dt`` | 0.02 | control period (s); a multiple of the substep |
    | ``substep`` | None | integrator substep (s); None = the network's 1 ms |
    | ``impairments`` | None | PD profile name, a path, or a list (``nms_gym.impairments``) |
    | ``initial_noise`` | None | rad, initial joint noise (half-width); None = the file's {p.initial_noise:g} |
    | ``episode_steps`` | 1000 | the episode length the env assumes for the last step's metrics (see HipSwing-v1) |
    | ``render_mode`` | None | ``"rgb_array"`` (480×480 stick figure, camera on the hip, ground drawn), ``"human"`` |
    | ``upper_controller`` | None | ``"agent"`` or ``"bg"``: the basal ganglia between the agent and the CPGs |
    | ``dopamine`` | None | with ``"bg"``: the circuit's dopamine level in [0, 1] |

    ## Version History
    * v0 (nms_gym 0.3): initial version (the walking network of issue 14, tuned set ``research/walk/walk_tuned.json``).
    """


WalkEnv.__doc__ = _doc()
