"""The hip-swing task: track a target swing period and amplitude of the driven hip (the seed paper's set-up).

The network is the seed paper's (trunk held, one right-hip CPG driving R Iliopsoas and R Glutei), in two versions:
``hip_swing_v1`` (:class:`HipSwingV1Task`, ``nms_gym/HipSwing-v1``: ``nms_gym/loop/hip_swing_v1.toml``, no ground,
the sensory neurons as the soft limit, θ_MLR as the flexion/extension balance) and ``hip_swing``
(:class:`HipSwingTask`, ``nms_gym/HipSwing-v0``: ``nms_gym/loop/hip_swing.toml``, whose toe strikes the ground).
The two differ only in their task file (``tasks/hip_swing_v1.toml`` / ``tasks/hip_swing.toml``: the network).
Targets P* (s) and A* (rad, peak-to-peak) are drawn per episode and may change once mid-episode (the paper's speed
change).

Online estimates (updated every control step from the hip angle):

* amplitude estimate ``A_est`` = peak-to-peak hip angle (rad) over the last measured period (the target period
  until a period has been measured), at most ``history`` control steps;
* period estimate ``P_est`` = time between the last two upward crossings of the hip angle through its running
  mean (exponential moving average with time constant ``mean_tau`` s); NaN until two crossings were seen.

Reward per step (weights from ``hip_swing.toml``; each term is also reported in ``info``; the reward is their sum,
in this order)::

    reward_period    = -w_period    * min(|P_est - P*| / P*, 1)      (1 while P_est is unknown)
    reward_amplitude = -w_amplitude * min(|A_est - A*| / A*, 1)
    reward_effort    = -w_effort    * mean over the driven muscles of u^2   (normalised excitation, end of step)
    reward_smooth    = -w_smooth    * mean((a_t - a_{t-1})^2) / 4    (normalised actions in [-1, 1])

No termination of its own: an episode ends by the time limit (or the engine's numerical failure). At the end the
episode's clinical metrics of the hip angle (:mod:`nms_gym.metrics`) go into the last info.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from .._config import ConfigError, TomlParams
from .._structs import struct_class
from ..body import layout
from ..loop import LoopConfig, LoopState
from ..loop.closed_loop import L_MN_E, L_MN_F, L_PF_E, L_PF_F
from ._swing import grown_trace, held_trunk_network, reset_swing, swing_arrays, trace_metrics, update_swing
from .base import InfoEntry, ObsEntry, Task, TaskKernels, field_index

__all__ = ["HipSwingParams", "HipSwingTask", "HipSwingV1Task"]

ACTIVITY_REF_RAD = 2.0
"""rad, peak-to-peak hip swing counted as full activity (tremor gate = 1 − activity): a 1 rad swing halves a resting
tremor [design]."""
HISTORY_S = 2.5
"""s, longest window of the amplitude estimate (a period beyond it is cut to it) [design]."""
METRICS_WARMUP_S = 3.0
"""s, start of the episode excluded from the clinical metrics (the rhythm's start-up transient) [design]."""
MAX_INITIAL_NOISE_RAD = 0.5
"""rad, the largest initial hip/knee perturbation: beyond it the knee starts outside its −160…−5° range."""
TRACE_CHUNK = 1024
"""control steps by which the episode's hip-angle trace grows (it always covers the whole episode)."""


@dataclass(frozen=True)
class HipSwingParams(TomlParams):
    """Swing-tracking task parameters (packaged defaults in ``nms_gym/tasks/hip_swing.toml``, the task of
    ``nms_gym/HipSwing-v0``; ``hip_swing_v1.toml`` derives from it)."""

    _toml = ("nms_gym.tasks", "hip_swing.toml")

    network: str  # packaged network file of nms_gym/loop (without .toml)
    period_range: tuple[float, float]  # s, target swing period P* drawn uniformly
    amplitude_range: tuple[float, float]  # rad, target peak-to-peak hip angle A* drawn uniformly
    change_probability: float  # probability that the targets change once during the episode
    change_time_range: tuple[float, float]  # s, time of that change (uniform)
    w_period: float
    w_amplitude: float
    w_effort: float
    w_smooth: float
    mean_tau: float = 2.0  # s, time constant of the running mean used for the period estimate
    initial_noise: float = 0.05  # rad, half-width of the initial hip/knee perturbation

    def __post_init__(self) -> None:
        for name in ("period_range", "amplitude_range", "change_time_range"):
            lo, hi = getattr(self, name)
            if not (0.0 <= lo <= hi):
                raise ConfigError(f"HipSwingParams.{name}: expected [low, high] with 0 <= low <= high, got {[lo, hi]}")
        if self.period_range[0] <= 0 or self.amplitude_range[0] <= 0:
            raise ConfigError("HipSwingParams: period_range and amplitude_range must be positive")
        if not 0.0 <= self.change_probability <= 1.0:
            raise ConfigError(
                f"HipSwingParams.change_probability: expected a probability, got {self.change_probability}"
            )
        for name in ("w_period", "w_amplitude", "w_effort", "w_smooth", "mean_tau", "initial_noise"):
            if getattr(self, name) < 0:
                raise ConfigError(f"HipSwingParams.{name}: must be >= 0, got {getattr(self, name)}")
        if self.initial_noise > MAX_INITIAL_NOISE_RAD:
            raise ConfigError(
                f"initial_noise: at most {MAX_INITIAL_NOISE_RAD} rad (the knee would start beyond its range), "
                f"got {self.initial_noise}"
            )

    @classmethod
    def packaged(cls, name: str) -> HipSwingParams:
        """A task file of the package, ``nms_gym/tasks/<name>.toml`` (``"hip_swing"`` or ``"hip_swing_v1"``)."""
        if name not in PACKAGED_TASK_FILES:
            raise ConfigError(f"task file: unknown {name!r}; valid are {list(PACKAGED_TASK_FILES)}")
        return cls.from_package(f"{name}.toml")


PACKAGED_TASK_FILES = ("hip_swing", "hip_swing_v1")
"""The hip-swing task files shipped in ``nms_gym/tasks``."""


OBSERVATIONS: tuple[ObsEntry, ...] = (
    ObsEntry("hip_angle", "rad", np.pi, -1.0, 1.0, "driven hip angle / pi (+ = flexion)", info="hip_angle"),
    ObsEntry("knee_angle", "rad", np.pi, -1.0, 1.0, "driven knee angle / pi (+ = hyperextension, flexion < 0)",
             info="knee_angle"),
    ObsEntry("ankle_angle", "rad", np.pi, -1.0, 1.0, "driven ankle angle / pi (+ = dorsiflexion)", info="ankle_angle"),
    ObsEntry("hip_speed", "rad/s", 10.0, -5.0, 5.0, "hip angular velocity / 10 rad/s"),
    ObsEntry("knee_speed", "rad/s", 10.0, -5.0, 5.0, "knee angular velocity / 10 rad/s"),
    ObsEntry("ankle_speed", "rad/s", 10.0, -5.0, 5.0, "ankle angular velocity / 10 rad/s"),
    ObsEntry("V_F", "1", 10.0, -3.0, 3.0, "flexor RG membrane potential / 10"),
    ObsEntry("q_F", "1", 100.0, -3.0, 3.0, "flexor RG slow current / 100"),
    ObsEntry("V_E", "1", 10.0, -3.0, 3.0, "extensor RG membrane potential / 10"),
    ObsEntry("q_E", "1", 100.0, -3.0, 3.0, "extensor RG slow current / 100"),
    ObsEntry("PF_F", "1", 1.0, 0.0, 1.0, "flexor pattern-formation output"),
    ObsEntry("PF_E", "1", 1.0, 0.0, 1.0, "extensor pattern-formation output"),
    ObsEntry("MN_F", "1", 1.0, 0.0, 1.0, "flexor motoneuron output (Iliopsoas excitation before impairments)"),
    ObsEntry("MN_E", "1", 1.0, 0.0, 1.0, "extensor motoneuron output (Glutei excitation before impairments)"),
    ObsEntry("act_flexor", "1", 1.0, 0.0, 1.0, "Iliopsoas active state a"),
    ObsEntry("act_extensor", "1", 1.0, 0.0, 1.0, "Glutei active state a"),
    ObsEntry("lce_flexor", "Lceopt", 1.0, 0.0, 3.0, "Iliopsoas CE length / Lceopt"),
    ObsEntry("lce_extensor", "Lceopt", 1.0, 0.0, 3.0, "Glutei CE length / Lceopt"),
    ObsEntry("force_flexor", "Fmax", 1.0, -0.1, 2.0, "Iliopsoas force / Fmax"),
    ObsEntry("force_extensor", "Fmax", 1.0, -0.1, 2.0, "Glutei force / Fmax"),
    ObsEntry("target_period", "s", 2.0, 0.0, 2.0, "target swing period / 2 s", info="target_period_s"),
    ObsEntry("target_amplitude", "rad", 1.0, 0.0, 2.0, "target peak-to-peak hip angle / 1 rad",
             info="target_amplitude_rad"),
    ObsEntry("period_estimate", "s", 2.0, 0.0, 2.0, "current period estimate / 2 s (0 while unknown)",
             info="period_estimate_s"),
    ObsEntry("amplitude_estimate", "rad", 1.0, 0.0, 2.0, "current peak-to-peak estimate / 1 rad",
             info="amplitude_estimate_rad"),
    ObsEntry("prev_i_inj", "1", 1.0, -1.0, 1.0, "previous normalised action: i_inj"),
    ObsEntry("prev_sigma_s", "1", 1.0, -1.0, 1.0, "previous normalised action: sigma_s"),
    ObsEntry("prev_alpha_MLR", "1", 1.0, -1.0, 1.0, "previous normalised action: alpha_MLR"),
    ObsEntry("prev_theta_MLR", "1", 1.0, -1.0, 1.0, "previous normalised action: theta_MLR"),
)
INFOS: tuple[InfoEntry, ...] = (
    InfoEntry("excitation_flexor", "1", "Iliopsoas excitation u (after impairments)"),
    InfoEntry("excitation_extensor", "1", "Glutei excitation u (after impairments)"),
)
REWARD_TERMS = ("reward_period", "reward_amplitude", "reward_effort", "reward_smooth")
OBS = field_index(OBSERVATIONS)  # the kernels' column names
INFO = field_index(INFOS)
TERM = field_index(REWARD_TERMS)
N_OBS = len(OBSERVATIONS)


HipSwingKernelState = struct_class("HipSwingKernelState", (
    "dt", "alpha", "hist", "pos", "filled", "mean", "prev", "last_cross", "period_est", "amp_est", "target",
    "target_next", "change_time", "w_period", "w_amplitude", "w_effort", "w_smooth", "hip", "knee", "ankle",
    "flexor", "extensor", "rg", "fmax_flexor", "fmax_extensor", "trace"), __name__, """The per-row arrays of the
    hip-swing task, as its compiled kernels read them (leading axis n).

    Attributes:
        dt: control period (s). alpha: running-mean update factor per control step.
        hist, pos, filled, mean, prev, last_cross, period_est, amp_est: the swing estimates
            (:func:`nms_gym.tasks._swing.update_swing`; ``period_est`` NaN while unknown).
        target: (n, 2) current P* (s), A* (rad). target_next: (n, 2) the targets after the change. change_time: (n,)
            time of the change (s), inf if none.
        w_period, w_amplitude, w_effort, w_smooth: the reward weights.
        hip, knee, ankle: the driven leg's joint angles' state rows (their speeds: + ``layout.QDOT.start``).
        flexor, extensor: the driven muscles. rg: the first CPG's first state row (V_F, q_F, V_E, q_E).
        fmax_flexor, fmax_extensor: their Fmax (N). trace: (n, capacity) the episode's hip angle (rad).""")


@nb.njit(cache=True, error_model="numpy")
def _step(ks, st, i, action, prev_action, steps, terms):
    """Row ``i``: the estimates (module docstring), the reward terms and the episode trace; no own termination."""
    hip = st.y[i, ks.hip]
    target = ks.target
    if st.t[i] >= ks.change_time[i]:
        target[i, 0] = ks.target_next[i, 0]
        target[i, 1] = ks.target_next[i, 1]
        ks.change_time[i] = np.inf
    update_swing(i, hip, st.t[i], ks.dt, ks.alpha, ks.hist, ks.pos, ks.filled, ks.mean, ks.prev, ks.last_cross,
                 ks.period_est, ks.amp_est, target[i, 0])  # fmt: skip
    pt = target[i, 0]
    at = target[i, 1]
    pe = ks.period_est[i]
    perr = abs(pe - pt) / pt if np.isfinite(pe) else 1.0
    aerr = abs(ks.amp_est[i] - at) / at
    eff = st.u[i, ks.flexor] ** 2 + st.u[i, ks.extensor] ** 2
    na = action.shape[1]
    sm = 0.0
    for j in range(na):
        sm += (action[i, j] - prev_action[i, j]) ** 2
    terms[i, TERM.reward_period] = -ks.w_period * min(perr, 1.0)
    terms[i, TERM.reward_amplitude] = -ks.w_amplitude * min(aerr, 1.0)
    terms[i, TERM.reward_effort] = -ks.w_effort * (eff / 2)
    terms[i, TERM.reward_smooth] = -ks.w_smooth * (sm / na) / 4.0
    ks.trace[i, min(steps[i], ks.trace.shape[1] - 1)] = hip
    return 0


@nb.njit(cache=True, error_model="numpy")
def _observe(ks, st, i, prev_action, obs, info):
    """Row ``i``'s observations (``OBSERVATIONS``) and info (``INFOS``), physical units."""
    y, layers, qd, rg = st.y, st.layers, layout.QDOT.start, ks.rg
    obs[i, OBS.hip_angle] = y[i, ks.hip]
    obs[i, OBS.knee_angle] = y[i, ks.knee]
    obs[i, OBS.ankle_angle] = y[i, ks.ankle]
    obs[i, OBS.hip_speed] = y[i, qd + ks.hip]
    obs[i, OBS.knee_speed] = y[i, qd + ks.knee]
    obs[i, OBS.ankle_speed] = y[i, qd + ks.ankle]
    obs[i, OBS.V_F] = y[i, rg]
    obs[i, OBS.q_F] = y[i, rg + 1]
    obs[i, OBS.V_E] = y[i, rg + 2]
    obs[i, OBS.q_E] = y[i, rg + 3]
    obs[i, OBS.PF_F] = layers[i, 0, L_PF_F]
    obs[i, OBS.PF_E] = layers[i, 0, L_PF_E]
    obs[i, OBS.MN_F] = layers[i, 0, L_MN_F]
    obs[i, OBS.MN_E] = layers[i, 0, L_MN_E]
    obs[i, OBS.act_flexor] = y[i, layout.ACT.start + ks.flexor]
    obs[i, OBS.act_extensor] = y[i, layout.ACT.start + ks.extensor]
    obs[i, OBS.lce_flexor] = y[i, layout.LCE.start + ks.flexor]
    obs[i, OBS.lce_extensor] = y[i, layout.LCE.start + ks.extensor]
    obs[i, OBS.force_flexor] = st.forces[i, ks.flexor] / ks.fmax_flexor
    obs[i, OBS.force_extensor] = st.forces[i, ks.extensor] / ks.fmax_extensor
    obs[i, OBS.target_period] = ks.target[i, 0]
    obs[i, OBS.target_amplitude] = ks.target[i, 1]
    pe = ks.period_est[i]
    obs[i, OBS.period_estimate] = pe if np.isfinite(pe) else 0.0
    obs[i, OBS.amplitude_estimate] = ks.amp_est[i]
    for k in range(4):
        obs[i, OBS.prev_i_inj + k] = prev_action[i, k]
    info[i, INFO.excitation_flexor] = st.u[i, ks.flexor]
    info[i, INFO.excitation_extensor] = st.u[i, ks.extensor]


class HipSwingTask(Task):
    """Track a target swing period and amplitude of the driven hip (see the module docstring)."""

    name = "hip_swing"
    Params = HipSwingParams
    observations = OBSERVATIONS
    infos = INFOS
    reward_terms = REWARD_TERMS
    kernels = TaskKernels(step=_step, observe=_observe)
    kernel_state_class = HipSwingKernelState

    @classmethod
    def loop_config(cls, params: HipSwingParams) -> LoopConfig:
        return held_trunk_network(params.network)

    def __init__(self, params: HipSwingParams, loop, n: int, control_dt: float, episode_steps: int | None = None):
        super().__init__(params, loop, n, control_dt, episode_steps)
        if loop.n_cpg < 1:
            raise ConfigError("hip_swing: the network needs at least one CPG (the driven hip's)")
        cpg = loop.config.cpgs[0]
        leg = cpg.joint.split("_", 1)[0]  # "R" or "L"
        self.joints = [layout.dof_index(f"{leg}_{j}") for j in ("hip", "knee", "ankle")]
        self.flexor = loop.flexor_muscles[0]
        self.extensor = loop.extensor_muscles[0]
        muscles = loop.body.params.muscles
        p = params
        self.kernel_state = HipSwingKernelState(
            **swing_arrays(n, control_dt, p.mean_tau, HISTORY_S, episode_steps, TRACE_CHUNK),
            target=np.zeros((n, 2)),
            target_next=np.zeros((n, 2)),
            change_time=np.full(n, np.inf),
            w_period=p.w_period, w_amplitude=p.w_amplitude, w_effort=p.w_effort, w_smooth=p.w_smooth,
            hip=self.joints[0], knee=self.joints[1], ankle=self.joints[2],
            flexor=self.flexor, extensor=self.extensor, rg=loop.nx,  # (the first CPG's RG states follow the body's)
            fmax_flexor=muscles[self.flexor].fmax, fmax_extensor=muscles[self.extensor].fmax,
        )  # fmt: skip
        self.step_capacity = self.kernel_state.trace.shape[1] - 1

    # -- per episode -----------------------------------------------------------------------------------------------
    def reset_rows(self, rows: np.ndarray, rngs: list[np.random.Generator], state: LoopState) -> None:
        p = self.params
        ks = self.kernel_state
        hip_knee = self.joints[:2]
        for i, rng in zip(rows, rngs, strict=True):
            state.y[i, hip_knee] += rng.uniform(-p.initial_noise, p.initial_noise, 2)
        for i, rng in zip(rows, rngs, strict=True):
            first = (rng.uniform(*p.period_range), rng.uniform(*p.amplitude_range))
            changes = rng.uniform() < p.change_probability
            t_change = rng.uniform(*p.change_time_range)
            second = (rng.uniform(*p.period_range), rng.uniform(*p.amplitude_range))
            ks.target[i] = first
            ks.target_next[i] = second if changes else first
            ks.change_time[i] = t_change if changes else np.inf
        reset_swing(ks, rows, state.y[rows, self.joints[0]])

    def before_step(self, max_steps: int) -> None:
        """Grow the episode trace so that step ``max_steps`` (the largest count after this step) fits."""
        self.kernel_state = grown_trace(self.kernel_state, max_steps, TRACE_CHUNK)
        self.step_capacity = self.kernel_state.trace.shape[1] - 1

    def activity(self) -> np.ndarray:
        return np.clip(self.kernel_state.amp_est / ACTIVITY_REF_RAD, 0.0, 1.0)

    # -- metrics ------------------------------------------------------------------------------------------------
    def episode_metrics(self, row: int, steps: int) -> dict[str, float]:
        """Clinical metrics of the episode so far (hip angle at the control rate, after the warm-up)."""
        return trace_metrics(self.kernel_state.trace[row], steps, self.control_dt, METRICS_WARMUP_S)


class HipSwingV1Task(HipSwingTask):
    """The hip-swing task of ``nms_gym/HipSwing-v1``: the same task on the v1 network (``tasks/hip_swing_v1.toml``)."""

    name = "hip_swing_v1"

    @classmethod
    def default_params(cls) -> HipSwingParams:
        return HipSwingParams.packaged("hip_swing_v1")
