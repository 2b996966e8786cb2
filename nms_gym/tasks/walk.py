"""The walking task: walk at a target speed on the free gait2de body, staying up, needing as little aid as possible.

The network is a walking network (default ``nms_gym/loop/walk.toml``: six joint CPGs of both legs, coupling
synapses, foot-load sensors, the equilibrium aid of :mod:`nms_gym.body.aid`); the task does not depend on which
network walks, only that it has a free body. The agent sets the descending commands of its CPGs (one shared
command, one per leg or one per joint: ``command_mode``). The aid's level (``aid``, in [0, 1]) is a per-row value
of the episode, set by ``reset(options={"aid": a})`` (a curriculum anneals it), not by the agent.

Online estimates (every control step, at the end of the step): the speed estimate ``v_est``, a moving average
(time constant ``speed_tau``) of the hip's forward speed; the body's ground reaction, stick-figure points and the
aid's generalised forces ``(F_x, F_y, M_θ)`` and power ``P_aid`` (one body evaluation per row at the step's state).

Reward per step (weights from ``walk.toml``; each term is also reported in ``info``; the engine sums them, in this
order)::

    reward_speed     = -w_speed     * min(|v_est - v*| / v*, 1)
    reward_alive     = +w_alive                                          (each step the body is up)
    reward_effort    = -w_effort    * mean over the 16 muscles of u^2
    reward_aid_work  = -w_aid_work  * max(P_aid, 0) / (m g * 1 m/s)
    reward_aid_force = -w_aid_force * (|F_x| + |F_y| + |M_θ| / 1 m) / (m g)
    reward_smooth    = -w_smooth    * mean((a_t - a_{t-1})^2) / 4       (normalised actions in [-1, 1])

Episode end (``terminated``; ``info["termination"]`` names the physical event, checked in this order):

* ``trunk_toppled_backward`` / ``trunk_toppled_forward``: the trunk's pitch (gait2de q2, + = leaning back) beyond
  ``pitch_backward_limit`` / below ``pitch_forward_limit``;
* ``hip_below_min_height``: the hip (the trunk's lower end) below ``min_hip_height`` (0.7 m);
* ``non_foot_ground_contact``: a body point other than a heel or a toe (trunk centre of mass, hip, knees, ankles)
  at or below the ground;
* ``runaway_speed``: ``v_est`` above ``max_speed`` or below ``min_speed``;
* ``muscle_domain_exit``: a muscle's CE length at or below zero with none of the above — the muscle model cannot
  continue (an excited CE shortening against a slack tendon). It is the consequence of a movement the body did not
  control, reported as such: the end info's ``failure`` gives the muscle and the body's pitch, hip height and speed.

At the end of every episode (however it ends) the last info holds its clinical gait metrics (``clinical_*``): the
metrics of :func:`nms_gym.gait.gait_metrics` over the strides after ``metrics_settle_s`` (speed, stride time and
length, cadence, stride-time CV, swing and double support %, hip ROM, knee peak flexion, GRF peaks, correlations
with result21), the ankle's plantarflexion at toe-off and the knee's flexion at heel strike, the time walked, and
the aid's shares: its positive work per second, its vertical impulse in % of the body weight's, its net horizontal
impulse per second and the RMS of its pitch moment; and the muscles' mean squared excitation (effort).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from .._config import ConfigError, TomlParams
from .._structs import struct_class
from ..body import layout
from ..body.aid import aid_trunk_loads, pack_aid
from ..body.kernels import NJD, NOUT, O_GRF, O_STICK, dyn_one
from ..gait import GaitRecording, detect_events, gait_metrics, gait_reference, push_off_and_landing
from ..loop import LoopConfig, LoopState
from ..loop.closed_loop import PARALLEL_MIN_ROWS
from ..neural.command import COMMAND
from ._swing import PREALLOCATED_STEPS, check_trace, grown_capacity
from .base import COMMAND_MODES, FIRST_TASK_CODE, InfoEntry, ObsEntry, Task, TaskKernels, field_index

__all__ = ["WalkParams", "WalkTask", "walk_observations"]

TRACE_CHUNK = 1024
"""control steps by which the episode trace grows (it always covers the whole episode)."""
MAX_INITIAL_NOISE_RAD = 0.2
"""rad, the largest initial joint perturbation (beyond it the start is no longer result21's heel strike)."""
_NON_FOOT = tuple(layout.STICK_NAMES.index(n) for n in ("TrunkCM", "Hip", "RKnee", "RAnkle", "LKnee", "LAnkle"))
_NON_FOOT_ROWS = np.array([O_STICK + 2 * k + 1 for k in _NON_FOOT], dtype=np.int64)  # their heights' output rows
_CONTACT_CHECK_HIP_M = 0.95  # m: only a hip lower than this can bring a knee or ankle to the ground [design]
# the episode trace's columns: q (9), GRF (6: R Fx, Fy, Mz, L Fx, Fy, Mz), the aid's F_x, F_y, M_θ and power, the
# muscles' mean squared excitation
TR_Q, TR_GRF, TR_AID, TR_EFFORT = 0, 9, 15, 19
N_TRACE = 20
# the state rows the kernels read by name: the hip's position and the trunk's pitch, and their speeds
X, Y, PITCH = layout.TRUNK_Q.start, layout.TRUNK_Q.start + 1, layout.TRUNK_Q.start + 2
VX, VY, VPITCH = layout.TRUNK_QDOT.start, layout.TRUNK_QDOT.start + 1, layout.TRUNK_QDOT.start + 2
GRF = field_index(("R_fx", "R_fy", "R_mz", "L_fx", "L_fy", "L_mz"))  # ``grf`` columns (N, N, N m)
AID = field_index(("fx", "fy", "mz", "power"))  # ``aidq`` columns: the aid's generalised forces (N, N, N m), power (W)
TERMINATIONS = ("trunk_toppled_backward", "trunk_toppled_forward", "hip_below_min_height", "non_foot_ground_contact",
                "runaway_speed", "muscle_domain_exit")  # fmt: skip
REWARD_TERMS = ("reward_speed", "reward_alive", "reward_effort", "reward_aid_work", "reward_aid_force",
                "reward_smooth")  # fmt: skip


@dataclass(frozen=True)
class WalkParams(TomlParams):
    """Walking-task parameters (packaged defaults and their sources in ``nms_gym/tasks/walk.toml``)."""

    _toml = ("nms_gym.tasks", "walk.toml")

    network: str
    command_mode: str
    aid: float
    target_speed_range: tuple[float, float]
    speed_change_probability: float
    speed_change_time_range: tuple[float, float]
    speed_tau: float
    w_speed: float
    w_alive: float
    w_effort: float
    w_aid_work: float
    w_aid_force: float
    w_smooth: float
    pitch_backward_limit: float
    pitch_forward_limit: float
    min_hip_height: float
    max_speed: float
    min_speed: float
    initial_noise: float = 0.0
    metrics_settle_s: float = 5.0

    def __post_init__(self) -> None:
        for f in ("aid", "speed_change_probability"):
            v = getattr(self, f)
            if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                raise ConfigError(f"WalkParams.{f}: expected a value in [0, 1], got {v!r}")
        if self.command_mode not in COMMAND_MODES:
            raise ConfigError(f"command_mode: expected one of {list(COMMAND_MODES)}, got {self.command_mode!r}")
        lo, hi = self.target_speed_range
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
            raise ConfigError(f"target_speed: expected a speed (m/s) > 0 or a range 0 < low <= high, got {[lo, hi]}")
        a, b = self.speed_change_time_range
        if not (math.isfinite(a) and math.isfinite(b) and 0.0 <= a <= b):
            raise ConfigError(f"WalkParams.speed_change_time_range: expected 0 <= low <= high, got {[a, b]}")
        for f in ("speed_tau", "min_hip_height", "max_speed", "pitch_backward_limit"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError(f"WalkParams.{f}: must be a positive number, got {v!r}")
        if not (math.isfinite(self.pitch_forward_limit) and self.pitch_forward_limit < 0.0):
            raise ConfigError(f"WalkParams.pitch_forward_limit: must be < 0 (rad), got {self.pitch_forward_limit!r}")
        if not (math.isfinite(self.min_speed) and self.min_speed < self.max_speed):
            raise ConfigError(f"WalkParams.min_speed: must be below max_speed, got {self.min_speed!r}")
        for f in ("w_speed", "w_alive", "w_effort", "w_aid_work", "w_aid_force", "w_smooth", "initial_noise",
                  "metrics_settle_s"):  # fmt: skip
            v = getattr(self, f)
            if not (math.isfinite(v) and v >= 0.0):
                raise ConfigError(f"WalkParams.{f}: must be >= 0, got {v!r}")
        if self.initial_noise > MAX_INITIAL_NOISE_RAD:
            raise ConfigError(f"initial_noise: at most {MAX_INITIAL_NOISE_RAD} rad, got {self.initial_noise}")


_JOINTS = layout.JOINT_NAMES


def walk_observations(cpg_names: tuple[str, ...], action_names: tuple[str, ...]) -> tuple[ObsEntry, ...]:
    """The observation table of a walking network with these CPGs and this action (its order is the kernel's)."""
    body = (
        ObsEntry("hip_height", "m", 1.0, 0.0, 2.0, "hip (trunk's lower end) height", info="hip_height_m"),
        ObsEntry("trunk_pitch", "rad", np.pi, -1.0, 1.0, "trunk pitch / pi (+ = leaning back)", info="trunk_pitch_rad"),
        ObsEntry("forward_speed", "m/s", 2.0, -5.0, 5.0, "hip forward speed / 2 m/s", info="forward_speed_m_s"),
        ObsEntry("vertical_speed", "m/s", 2.0, -5.0, 5.0, "hip vertical speed / 2 m/s"),
        ObsEntry("pitch_rate", "rad/s", 10.0, -5.0, 5.0, "trunk pitch rate / 10 rad/s"),
    )
    joints = tuple(ObsEntry(f"{j}_angle", "rad", np.pi, -1.0, 1.0, f"{j} angle / pi (hip + flexion, knee - flexion, "
                            "ankle + dorsiflexion)") for j in _JOINTS)  # fmt: skip
    speeds = tuple(ObsEntry(f"{j}_speed", "rad/s", 10.0, -5.0, 5.0, f"{j} angular velocity / 10 rad/s")
                   for j in _JOINTS)  # fmt: skip
    loads = (ObsEntry("R_foot_load", "BW", 1.0, 0.0, 5.0, "right foot's vertical ground reaction / body weight"),
             ObsEntry("L_foot_load", "BW", 1.0, 0.0, 5.0, "left foot's vertical ground reaction / body weight"))
    rg = []
    for c in cpg_names:
        rg += [ObsEntry(f"{c}_V_F", "1", 10.0, -3.0, 3.0, f"{c} CPG flexor RG membrane potential / 10"),
               ObsEntry(f"{c}_q_F", "1", 100.0, -3.0, 3.0, f"{c} CPG flexor RG slow current / 100"),
               ObsEntry(f"{c}_V_E", "1", 10.0, -3.0, 3.0, f"{c} CPG extensor RG membrane potential / 10"),
               ObsEntry(f"{c}_q_E", "1", 100.0, -3.0, 3.0, f"{c} CPG extensor RG slow current / 100")]
    task = (ObsEntry("speed_estimate", "m/s", 2.0, -5.0, 5.0, "speed estimate v_est / 2 m/s",
                     info="speed_estimate_m_s"),
            ObsEntry("target_speed", "m/s", 2.0, 0.0, 2.0, "target speed / 2 m/s", info="target_speed_m_s"),
            ObsEntry("aid_level", "1", 1.0, 0.0, 1.0, "the equilibrium aid's level this episode", info="aid_level"))
    prev = tuple(ObsEntry(f"prev_{a}", "1", 1.0, -1.0, 1.0, f"previous normalised action: {a}") for a in action_names)
    return body + joints + speeds + loads + tuple(rg) + task + prev


N_BODY_OBS = 5 + 2 * layout.NJOINTS + 2  # body rows before the RG states
_FIXED = walk_observations((), ())  # (the table without CPGs and actions: its fixed entries)
BODY = field_index(_FIXED[:N_BODY_OBS])  # the kernels' column names: the body's entries from column 0,
TASK = field_index(_FIXED[N_BODY_OBS:])  # the task's from column ``o_task`` (after the CPGs' 4 each)
INFOS: tuple[InfoEntry, ...] = (
    InfoEntry("aid_power_w", "W", "the aid's power on the body (+ = it does work)"),
    InfoEntry("distance_m", "m", "the hip's forward position (distance walked from the start)"),
)
INFO = field_index(INFOS)
TERM = field_index(REWARD_TERMS)

WalkKernelState = struct_class("WalkKernelState", (
    "dt", "alpha", "target", "target_next", "change_time", "v_est", "aid", "aid_pack", "P", "bw", "w_speed",
    "w_alive", "w_effort", "w_aid_work", "w_aid_force", "w_smooth", "pitch_backward_limit", "pitch_forward_limit",
    "min_hip_height", "max_speed", "min_speed", "rg_rows", "o_task", "grf", "aidq", "xs", "us", "ms", "out", "jd",
    "trace", "low", "prepared"), __name__, """The per-row arrays of the walking task, as its compiled kernels read
    them (leading axis n).

    Attributes:
        dt: control period (s). alpha: the speed estimate's update factor per control step.
        target, target_next, change_time: (n,) target speed (m/s), the target after the change, its time (s; inf if
            none). v_est: (n,) speed estimate (m/s). aid: (n,) the aid's level of the rows' episodes.
        aid_pack: (NAID,) the network's aid at level 1 (:func:`~nms_gym.body.aid.pack_aid`). P: the body's packed
            parameters. bw: body weight (N).
        w_speed … w_smooth: the reward weights. pitch_backward_limit … min_speed: the termination limits.
        rg_rows: (n_cpg,) int64 first state row of each CPG. o_task: the observation column of ``speed_estimate``.
        grf: (n, 6) the ground reaction at the last step (N). aidq: (n, 4) the aid's F_x, F_y, M_θ, power.
        xs, us, ms, out, jd: one body evaluation's scratch. trace: (n, capacity, N_TRACE) the episode's trace.
        low: (n,) the lowest non-foot point's height (m; inf when the hip is too high for one to reach the ground).
        prepared: (1,) int64, 1 when :meth:`WalkTask.prepare_step` has evaluated every row's body for this step (in
            threads), 0 when the step kernel does it.""")


@nb.njit(cache=True, error_model="numpy", nogil=True)
def _evaluate_rows(ks, y, u, first, stop):
    """:func:`_evaluate` of rows ``first .. stop - 1`` with scratch of its own (threads may run disjoint ranges)."""
    xs, us, ms = np.empty(layout.NSTATES), np.empty(layout.NMUS), np.zeros(layout.NDOF)
    out, jd = np.empty(NOUT), np.empty(NJD)
    for i in range(first, stop):
        ks.low[i] = _evaluate(ks, y, u, i, xs, us, ms, out, jd)


@nb.njit(cache=True, error_model="numpy")
def _evaluate(ks, y, u, i, xs, us, ms, out, jd):
    """Row ``i``'s body evaluation at its state (scratch ``xs, us, ms, out, jd``): GRF and the aid's loads into
    ``ks.grf`` / ``ks.aidq``; returns the lowest height of a non-foot point (m; inf when the hip is too high for any to
    reach the ground)."""
    for k in range(xs.shape[0]):
        xs[k] = y[i, k]
    for k in range(us.shape[0]):
        us[k] = u[i, k]
    dyn_one(xs, us, ms, bool(False), ks.P, out, jd, bool(False))  # noqa: UP018 (non-literal: body.kernels)
    for k in range(6):
        ks.grf[i, k] = out[O_GRF + k]
    g = ks.aid[i]
    fx, fy, mz = aid_trunk_loads(xs[Y], xs[PITCH], xs[VX], xs[VY], xs[VPITCH], ks.aid_pack, 0)
    fx *= g
    fy *= g
    mz *= g
    ks.aidq[i, AID.fx] = fx
    ks.aidq[i, AID.fy] = fy
    ks.aidq[i, AID.mz] = mz
    ks.aidq[i, AID.power] = fx * xs[VX] + fy * xs[VY] + mz * xs[VPITCH]
    low = np.inf
    if xs[Y] < _CONTACT_CHECK_HIP_M:
        for r in _NON_FOOT_ROWS:
            low = min(low, out[r])
    return low


@nb.njit(cache=True, error_model="numpy")
def _record(ks, y, i, k, effort):
    """Row ``i``'s trace entry ``k`` (clipped to the capacity)."""
    tr = ks.trace
    k = min(k, tr.shape[1] - 1)
    tr[i, k, TR_EFFORT] = effort
    for j in range(9):
        tr[i, k, TR_Q + j] = y[i, j]
    for j in range(6):
        tr[i, k, TR_GRF + j] = ks.grf[i, j]
    for j in range(4):
        tr[i, k, TR_AID + j] = ks.aidq[i, j]


@nb.njit(cache=True, error_model="numpy")
def _step(ks, st, i, action, prev_action, steps, terms):
    """Row ``i``: the estimates, the reward terms, the trace and the physical terminations (module docstring)."""
    y, t, u = st.y, st.t, st.u
    na = action.shape[1]
    nu = u.shape[1]
    bw = ks.bw
    if t[i] >= ks.change_time[i]:
        ks.target[i] = ks.target_next[i]
        ks.change_time[i] = np.inf
    ks.v_est[i] += ks.alpha * (y[i, VX] - ks.v_est[i])
    low = ks.low[i] if ks.prepared[0] else _evaluate(ks, y, u, i, ks.xs, ks.us, ks.ms, ks.out, ks.jd)
    vt = ks.target[i]
    eff = 0.0
    for j in range(nu):
        eff += u[i, j] ** 2
    _record(ks, y, i, steps[i], eff / nu)
    sm = 0.0
    for j in range(na):
        sm += (action[i, j] - prev_action[i, j]) ** 2
    fx, fy, mz, pw = ks.aidq[i, AID.fx], ks.aidq[i, AID.fy], ks.aidq[i, AID.mz], ks.aidq[i, AID.power]
    terms[i, TERM.reward_speed] = -ks.w_speed * min(abs(ks.v_est[i] - vt) / vt, 1.0)
    terms[i, TERM.reward_alive] = ks.w_alive
    terms[i, TERM.reward_effort] = -ks.w_effort * (eff / nu)
    terms[i, TERM.reward_aid_work] = -ks.w_aid_work * max(pw, 0.0) / bw
    terms[i, TERM.reward_aid_force] = -ks.w_aid_force * (abs(fx) + abs(fy) + abs(mz)) / bw
    terms[i, TERM.reward_smooth] = -ks.w_smooth * (sm / na) / 4.0
    pitch = y[i, PITCH]
    if pitch > ks.pitch_backward_limit:
        return FIRST_TASK_CODE  # TERMINATIONS' order
    if pitch < ks.pitch_forward_limit:
        return FIRST_TASK_CODE + 1
    if y[i, Y] < ks.min_hip_height:
        return FIRST_TASK_CODE + 2
    if low <= 0.0:
        return FIRST_TASK_CODE + 3
    if ks.v_est[i] > ks.max_speed or ks.v_est[i] < ks.min_speed:
        return FIRST_TASK_CODE + 4
    for j in range(nu):
        if y[i, layout.LCE.start + j] <= 0.0:
            return FIRST_TASK_CODE + 5
    return 0


@nb.njit(cache=True, error_model="numpy")
def _observe(ks, st, i, prev_action, obs, info):
    """Row ``i``'s observations (the instance's table) and info (``INFOS``), physical units."""
    y = st.y
    rg = ks.rg_rows
    nj = layout.NJOINTS
    obs[i, BODY.hip_height] = y[i, Y]
    obs[i, BODY.trunk_pitch] = y[i, PITCH]
    obs[i, BODY.forward_speed] = y[i, VX]
    obs[i, BODY.vertical_speed] = y[i, VY]
    obs[i, BODY.pitch_rate] = y[i, VPITCH]
    for j in range(nj):
        obs[i, BODY.R_hip_angle + j] = y[i, layout.TRUNK_Q.stop + j]
        obs[i, BODY.R_hip_speed + j] = y[i, layout.TRUNK_QDOT.stop + j]
    obs[i, BODY.R_foot_load] = ks.grf[i, GRF.R_fy] / ks.bw
    obs[i, BODY.L_foot_load] = ks.grf[i, GRF.L_fy] / ks.bw
    for c in range(rg.shape[0]):
        for k in range(4):
            obs[i, N_BODY_OBS + 4 * c + k] = y[i, rg[c] + k]
    o = ks.o_task
    obs[i, o + TASK.speed_estimate] = ks.v_est[i]
    obs[i, o + TASK.target_speed] = ks.target[i]
    obs[i, o + TASK.aid_level] = ks.aid[i]
    for k in range(prev_action.shape[1]):
        obs[i, o + len(TASK) + k] = prev_action[i, k]
    info[i, INFO.aid_power_w] = ks.aidq[i, AID.power]
    info[i, INFO.distance_m] = y[i, X]


def _action_names(groups: tuple[str, ...]) -> tuple[str, ...]:
    if len(groups) == 1:
        return tuple(f.name for f in COMMAND)
    return tuple(f"{g}_{f.name}" for g in groups for f in COMMAND)


class WalkTask(Task):
    """Walk at a target speed, staying up, with little effort and little aid (see the module docstring)."""

    name = "walk"
    Params = WalkParams
    infos = INFOS
    reward_terms = REWARD_TERMS
    terminations = TERMINATIONS
    kernels = TaskKernels(step=_step, observe=_observe)
    kernel_state_class = WalkKernelState
    observations: tuple[ObsEntry, ...] = ()  # (set per instance: the table depends on the network and the mode)

    @classmethod
    def loop_config(cls, params: WalkParams) -> LoopConfig:
        cfg = LoopConfig.named(params.network)
        if cfg.fixed_trunk is not None:
            raise ConfigError(f"network: {params.network!r} holds the trunk; the walking task needs a free body")
        if cfg.aid is None:
            if params.aid > 0:
                raise ConfigError(f"aid: the network {params.network!r} has no [aid] table (only aid = 0 is possible)")
            return cfg
        return dataclasses.replace(cfg, aid=cfg.aid.at(1.0))  # level 1: the rows' levels are the loop's aid gains

    def __init__(self, params: WalkParams, loop, n: int, control_dt: float, episode_steps: int | None = None):
        super().__init__(params, loop, n, control_dt, episode_steps)
        self.has_aid = loop.body.aid is not None
        self.action_names = _action_names(self.command.groups)
        self.observations = walk_observations(tuple(c.name for c in loop.config.cpgs), self.action_names)
        p = params
        if episode_steps:
            check_trace(n, episode_steps, 8 * N_TRACE)
        cap = (min(episode_steps, PREALLOCATED_STEPS) if episode_steps else TRACE_CHUNK) + 1
        bp = loop.body.params
        aid_pack = pack_aid(loop.body.aid, bp) if self.has_aid else np.zeros(10)
        self.kernel_state = WalkKernelState(
            dt=float(control_dt), alpha=control_dt / max(p.speed_tau, control_dt),
            target=np.full(n, p.target_speed_range[0]), target_next=np.full(n, p.target_speed_range[0]),
            change_time=np.full(n, np.inf), v_est=np.zeros(n), aid=np.full(n, p.aid if self.has_aid else 0.0),
            aid_pack=aid_pack, P=np.ascontiguousarray(loop.body.handle.P), bw=float(bp.body_weight),
            w_speed=p.w_speed, w_alive=p.w_alive, w_effort=p.w_effort, w_aid_work=p.w_aid_work,
            w_aid_force=p.w_aid_force, w_smooth=p.w_smooth, pitch_backward_limit=p.pitch_backward_limit,
            pitch_forward_limit=p.pitch_forward_limit, min_hip_height=p.min_hip_height, max_speed=p.max_speed,
            min_speed=p.min_speed,
            rg_rows=np.array([loop.nx + 4 * c for c in range(loop.n_cpg)], dtype=np.int64),
            o_task=N_BODY_OBS + 4 * loop.n_cpg,
            grf=np.zeros((n, 6)), aidq=np.zeros((n, 4)), xs=np.zeros(layout.NSTATES), us=np.zeros(layout.NMUS),
            ms=np.zeros(layout.NDOF), out=np.zeros(NOUT), jd=np.zeros(NJD), trace=np.zeros((n, cap, N_TRACE)),
            low=np.full(n, np.inf), prepared=np.zeros(1, dtype=np.int64),
        )  # fmt: skip
        self.step_capacity = cap - 1

    # -- the aid's level: a per-row value of the episode ------------------------------------------------------------
    def aid_levels(self) -> np.ndarray | None:
        """(n,) the rows' aid levels (the engine writes them into the loop's aid gain), or None without an aid."""
        return self.kernel_state.aid if self.has_aid else None

    # -- per episode -----------------------------------------------------------------------------------------------
    def reset_rows(self, rows: np.ndarray, rngs: list[np.random.Generator], state: LoopState) -> None:
        p = self.params
        ks = self.kernel_state
        joints = slice(layout.TRUNK_Q.stop, layout.NDOF)
        if p.initial_noise > 0:
            for i, rng in zip(rows, rngs, strict=True):
                state.y[i, joints] += rng.uniform(-p.initial_noise, p.initial_noise, layout.NJOINTS)
        lo, hi = p.target_speed_range
        for i, rng in zip(rows, rngs, strict=True):
            first = rng.uniform(lo, hi) if hi > lo else lo
            changes = p.speed_change_probability > 0 and rng.uniform() < p.speed_change_probability
            if changes:
                t_change = rng.uniform(*p.speed_change_time_range)
                second = rng.uniform(lo, hi) if hi > lo else lo
            ks.target[i] = first
            ks.target_next[i] = second if changes else first
            ks.change_time[i] = t_change if changes else np.inf
        ks.v_est[rows] = state.y[rows, layout.QDOT.start]
        for i in rows:  # the ground reaction and the aid's loads at the start, as the step kernel evaluates them
            ks.low[i] = _evaluate(ks, state.y, state.u, i, ks.xs, ks.us, ks.ms, ks.out, ks.jd)
        x = state.y[rows, : layout.NSTATES]
        tr = ks.trace
        tr[rows, 0, TR_Q : TR_Q + 9] = x[:, : layout.NDOF]
        tr[rows, 0, TR_GRF : TR_GRF + 6] = ks.grf[rows]
        tr[rows, 0, TR_AID : TR_AID + 4] = ks.aidq[rows]
        tr[rows, 0, TR_EFFORT] = 0.0

    def before_step(self, max_steps: int) -> None:
        """Grow the episode trace so that step ``max_steps`` fits."""
        ks = self.kernel_state
        cap = ks.trace.shape[1] - 1
        if max_steps > cap:
            new = grown_capacity(cap, max_steps, TRACE_CHUNK)
            check_trace(ks.trace.shape[0], new, 8 * N_TRACE)
            grown = np.zeros((ks.trace.shape[0], new + 1, N_TRACE))
            grown[:, : cap + 1] = ks.trace
            self.kernel_state = ks._replace(trace=grown)
            self.step_capacity = new

    def prepare_step(self, state: LoopState) -> None:
        """Evaluate every row's body (ground reaction, stick points, the aid's loads) in the loop's threads when the
        batch is split over them (:attr:`~nms_gym.loop.ClosedLoop.threads`); otherwise the step kernel does it."""
        ks = self.kernel_state
        n = self.n
        threads = min(self.loop.threads, -(-n // 64))
        if n < PARALLEL_MIN_ROWS or threads < 2:
            ks.prepared[0] = 0
            return
        edges = [n * j // threads for j in range(threads + 1)]
        pool = self.loop.thread_pool(threads)
        futures = [pool.submit(_evaluate_rows, ks, state.y, state.u, edges[j], edges[j + 1]) for j in range(threads)]
        for f in futures:
            f.result()
        ks.prepared[0] = 1

    def activity(self) -> np.ndarray:
        return np.clip(np.abs(self.kernel_state.v_est) / 1.1, 0.0, 1.0)

    # -- metrics ------------------------------------------------------------------------------------------------
    def trace(self, row: int, steps: int) -> np.ndarray:
        """(steps + 1, N_TRACE) the row's episode trace: q (9), GRF (6), the aid's F_x, F_y, M_θ and power, the mean
    squared excitation."""
        return self.kernel_state.trace[row, : steps + 1]

    def failure_message(self, row: int, state: LoopState) -> str:
        """What a muscle-domain exit ends on: the muscle, and the body's pitch, hip height and speed then."""
        y = state.y[row]
        lce = y[layout.LCE]
        bad = layout.MUSCLE_NAMES[int(np.argmin(lce))]
        return (f"CE length of {bad} <= 0 at t = {state.t[row]:.3f} s (the muscle model's domain ends) with trunk "
                f"pitch {np.degrees(y[2]):.1f} deg, hip height {y[1]:.3f} m, speed estimate "
                f"{self.kernel_state.v_est[row]:.2f} m/s: the consequence of an uncontrolled movement")  # fmt: skip

    def episode_metrics(self, row: int, steps: int) -> dict[str, float]:
        """Clinical gait metrics of the episode so far (module docstring)."""
        return walk_trace_metrics(self.trace(row, steps), self.control_dt, self.params.metrics_settle_s,
                                  self.loop.body.params.body_mass, self.loop.body.params.body_weight)  # fmt: skip


EPISODE_METRIC_NAMES = (
    "walked_s", "speed_m_s", "stride_time_s", "stride_time_cv_pct", "stride_length_m", "cadence_steps_min",
    "swing_pct", "double_support_pct", "hip_rom_deg", "knee_peak_flexion_deg", "ankle_plantarflexion_toe_off_deg",
    "knee_flexion_heel_strike_deg", "grf_first_peak_bw", "grf_second_peak_bw", "corr_hip", "corr_knee", "corr_ankle",
    "n_strides", "aid_positive_work_j_per_s", "aid_net_work_j_per_s", "harness_impulse_pct_bw",
    "guidance_impulse_n_s_per_s", "pitch_moment_rms_n_m", "effort_mean_u2",
)  # fmt: skip
"""The episode metrics of the walking task (the last info's ``clinical_<name>``)."""


def walk_trace_metrics(trace: np.ndarray, dt: float, settle_s: float, body_mass: float, body_weight: float
                       ) -> dict[str, float]:  # fmt: skip
    """:data:`EPISODE_METRIC_NAMES` of an episode trace (``WalkTask.trace``) sampled every ``dt`` s: gait metrics over
    the samples from ``settle_s`` on (at most half the episode), NaN where undefined."""
    out = dict.fromkeys(EPISODE_METRIC_NAMES, math.nan)
    bad = np.flatnonzero(~np.all(np.isfinite(trace), axis=1))
    if bad.size:  # a numerical failure: the episode up to its last finite sample
        trace = trace[: max(int(bad[0]), 1)]
    k = trace.shape[0]
    t = np.arange(k) * dt
    out["walked_s"] = float(t[-1])
    keep = t >= min(settle_s, 0.5 * t[-1])
    if keep.sum() < 3:
        out["n_strides"] = 0.0
        return out
    tr = trace[keep]
    tt = t[keep]
    rec = GaitRecording.from_gait2de(tt, tr[:, TR_Q : TR_Q + 9], tr[:, TR_GRF : TR_GRF + 6], body_mass_kg=body_mass)
    ev = detect_events(rec)
    m = gait_metrics(rec, reference=gait_reference(), events=ev).as_dict()
    m["cadence_steps_min"] = m.pop("cadence_steps_per_min")
    for name in EPISODE_METRIC_NAMES:
        if name in m:
            out[name] = float(m[name])
    out.update(push_off_and_landing(rec, ev))
    span = tt[-1] - tt[0]
    if span > 0:
        fx, fy, mz, pw = (tr[:, TR_AID + j] for j in range(4))
        out["aid_positive_work_j_per_s"] = float(np.trapezoid(np.maximum(pw, 0.0), tt) / span)
        out["aid_net_work_j_per_s"] = float(np.trapezoid(pw, tt) / span)
        out["harness_impulse_pct_bw"] = float(100.0 * np.trapezoid(fy, tt) / (body_weight * span))
        out["guidance_impulse_n_s_per_s"] = float(np.trapezoid(fx, tt) / span)
        out["pitch_moment_rms_n_m"] = float(np.sqrt(np.mean(mz**2)))
        out["effort_mean_u2"] = float(np.mean(tr[1:, TR_EFFORT]) if tr.shape[0] > 1 else np.nan)
    return out
