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

import math
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np
from numba.experimental import structref

from .._config import ConfigError, TomlParams
from .._structs import KernelStruct, StructType, declare_struct
from ..body import layout
from ..loop import LoopConfig, LoopState
from ..loop.closed_loop import L_MN_E, L_MN_F, L_PF_E, L_PF_F
from ._swing import grown_trace, held_trunk_network, reset_swing, swing_arrays, trace_metrics, update_swing
from .base import ObsEntry, Task, TaskKernels, observation_bounds, register_task_kernels, write_observation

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
    ObsEntry("hip_angle", "rad", np.pi, -1.0, 1.0, "driven hip angle / pi (+ = flexion)"),
    ObsEntry("knee_angle", "rad", np.pi, -1.0, 1.0, "driven knee angle / pi (+ = hyperextension, flexion < 0)"),
    ObsEntry("ankle_angle", "rad", np.pi, -1.0, 1.0, "driven ankle angle / pi (+ = dorsiflexion)"),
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
    ObsEntry("target_period", "s", 2.0, 0.0, 2.0, "target swing period / 2 s"),
    ObsEntry("target_amplitude", "rad", 1.0, 0.0, 2.0, "target peak-to-peak hip angle / 1 rad"),
    ObsEntry("period_estimate", "s", 2.0, 0.0, 2.0, "current period estimate / 2 s (0 while unknown)"),
    ObsEntry("amplitude_estimate", "rad", 1.0, 0.0, 2.0, "current peak-to-peak estimate / 1 rad"),
    ObsEntry("prev_i_inj", "1", 1.0, -1.0, 1.0, "previous normalised action: i_inj"),
    ObsEntry("prev_sigma_s", "1", 1.0, -1.0, 1.0, "previous normalised action: sigma_s"),
    ObsEntry("prev_alpha_MLR", "1", 1.0, -1.0, 1.0, "previous normalised action: alpha_MLR"),
    ObsEntry("prev_theta_MLR", "1", 1.0, -1.0, 1.0, "previous normalised action: theta_MLR"),
)
REWARD_TERMS = ("reward_period", "reward_amplitude", "reward_effort", "reward_smooth")
_OBS_SCALE, _OBS_LOW32, _OBS_HIGH32 = observation_bounds(OBSERVATIONS)
_OBS_LOW = _OBS_LOW32.astype(np.float64)  # float64 copies for the compiled normalisation
_OBS_HIGH = _OBS_HIGH32.astype(np.float64)
N_OBS = len(OBSERVATIONS)
_N_STATE_OBS = 10  # leg angles and speeds, then the RG states: y[:, rows[0:10]]
_N_MUSCLE_OBS = 4  # activations and CE lengths of the driven muscles: y[:, rows[10:14]]


@structref.register
class HipSwingStateType(StructType):
    """numba type of :class:`HipSwingKernelState`."""


@declare_struct(HipSwingStateType)
class HipSwingKernelState(KernelStruct):
    """The per-row arrays of the hip-swing task, as its compiled kernels read them (leading axis n).

    Attributes:
        dt: control period (s).
        alpha: running-mean update factor per control step.
        hist: (n, history) hip angle (rad) of the last control steps, a ring buffer.
        pos: (n,) int64 write position of ``hist``.
        filled: (n,) int64 valid entries of ``hist``.
        mean: (n,) running mean of the hip angle (rad).
        prev: (n,) hip angle at the previous step (rad).
        last_cross: (n,) time of the last upward mean crossing (s), NaN before the first.
        period_est: (n,) P_est (s), NaN while unknown.
        amp_est: (n,) A_est (rad).
        target: (n, 2) current P* (s), A* (rad).
        target_next: (n, 2) the targets after the change.
        change_time: (n,) time of the change (s), inf if none.
        weights: (4,) w_period, w_amplitude, w_effort, w_smooth.
        rows: (14,) int64 state rows observed: hip, knee, ankle, their speeds, the RG's 4, a and Lce of the driven
            flexor and extensor.
        driven: (2,) int64 the driven flexor and extensor muscles.
        fmax: (2,) their Fmax (N).
        trace: (n, capacity) the episode's hip angle at the control steps (rad).
    """

    _fields = ("dt", "alpha", "hist", "pos", "filled", "mean", "prev", "last_cross", "period_est", "amp_est",
               "target", "target_next", "change_time", "weights", "rows", "driven", "fmax", "trace")  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _step(ks, st, action, prev_action, steps, terms, code):
    """The estimates (module docstring), the reward terms and the episode trace of every row; no own termination."""
    y, t, u = st.y, st.t, st.u
    dt, alpha = ks.dt, ks.alpha
    hist, pos, filled, mean, prev = ks.hist, ks.pos, ks.filled, ks.mean, ks.prev
    last_cross, period_est, amp_est = ks.last_cross, ks.period_est, ks.amp_est
    target, target_next, change_time = ks.target, ks.target_next, ks.change_time
    w, driven, trace = ks.weights, ks.driven, ks.trace
    hip_row = ks.rows[0]
    n = y.shape[0]
    nd = driven.shape[0]
    na = action.shape[1]
    cap = trace.shape[1] - 1
    for i in range(n):
        hip = y[i, hip_row]
        # estimates
        if t[i] >= change_time[i]:
            target[i, 0] = target_next[i, 0]
            target[i, 1] = target_next[i, 1]
            change_time[i] = np.inf
        update_swing(i, hip, t[i], dt, alpha, hist, pos, filled, mean, prev, last_cross, period_est, amp_est,
                     target[i, 0])  # fmt: skip
        # reward terms
        pt = target[i, 0]
        at = target[i, 1]
        perr = abs(period_est[i] - pt) / pt if np.isfinite(period_est[i]) else 1.0
        aerr = abs(amp_est[i] - at) / at
        eff = 0.0
        for j in range(nd):
            eff += u[i, driven[j]] ** 2
        sm = 0.0
        for j in range(na):
            sm += (action[i, j] - prev_action[i, j]) ** 2
        terms[i, 0] = -w[0] * min(perr, 1.0)
        terms[i, 1] = -w[1] * min(aerr, 1.0)
        terms[i, 2] = -w[2] * (eff / nd)
        terms[i, 3] = -w[3] * (sm / na) / 4.0
        trace[i, min(steps[i], cap)] = hip


@nb.njit(cache=True, error_model="numpy")
def _observe(ks, st, prev_action, out):
    """Observation rows (n, N_OBS), in ``OBSERVATIONS`` order, normalised into the float32 array ``out``."""
    y, layers, forces = st.y, st.layers, st.forces
    rows, driven, fmax = ks.rows, ks.driven, ks.fmax
    target, period_est, amp_est = ks.target, ks.period_est, ks.amp_est
    n = y.shape[0]
    row = np.empty(N_OBS)
    for i in range(n):
        for k in range(_N_STATE_OBS):
            row[k] = y[i, rows[k]]
        row[10] = layers[i, 0, L_PF_F]
        row[11] = layers[i, 0, L_PF_E]
        row[12] = layers[i, 0, L_MN_F]
        row[13] = layers[i, 0, L_MN_E]
        for k in range(_N_MUSCLE_OBS):
            row[14 + k] = y[i, rows[_N_STATE_OBS + k]]
        row[18] = forces[i, driven[0]] / fmax[0]
        row[19] = forces[i, driven[1]] / fmax[1]
        row[20] = target[i, 0]
        row[21] = target[i, 1]
        pe = period_est[i]
        row[22] = pe if np.isfinite(pe) else 0.0
        row[23] = amp_est[i]
        for k in range(4):
            row[24 + k] = prev_action[i, k]
        write_observation(row, _OBS_SCALE, _OBS_LOW, _OBS_HIGH, out, i)


register_task_kernels(HipSwingKernelState, TaskKernels(step=_step, observe=_observe))


class HipSwingTask(Task):
    """Track a target swing period and amplitude of the driven hip (see the module docstring)."""

    name = "hip_swing"
    Params = HipSwingParams
    observations = OBSERVATIONS
    reward_terms = REWARD_TERMS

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
        fmax = np.array([loop.body.params.muscles[i].fmax for i in (self.flexor, self.extensor)])
        qd = layout.QDOT.start
        rg = loop.nx  # the first CPG's RG states follow the body rows
        rows = np.array(
            [*self.joints, *(qd + j for j in self.joints), rg, rg + 1, rg + 2, rg + 3,
             layout.ACT.start + self.flexor, layout.ACT.start + self.extensor,
             layout.LCE.start + self.flexor, layout.LCE.start + self.extensor],
            dtype=np.int64,
        )  # fmt: skip
        p = params
        self.kernel_state = HipSwingKernelState(
            **swing_arrays(n, control_dt, p.mean_tau, HISTORY_S, episode_steps, TRACE_CHUNK),
            target=np.zeros((n, 2)),
            target_next=np.zeros((n, 2)),
            change_time=np.full(n, np.inf),
            weights=np.array([p.w_period, p.w_amplitude, p.w_effort, p.w_smooth]),
            rows=rows,
            driven=np.array([self.flexor, self.extensor], dtype=np.int64),
            fmax=fmax,
        )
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

    def observe(self, state: LoopState, prev_action: np.ndarray, out: np.ndarray) -> None:
        _observe(self.kernel_state, state, prev_action, out)

    def activity(self) -> np.ndarray:
        return np.clip(self.kernel_state.amp_est / ACTIVITY_REF_RAD, 0.0, 1.0)

    # -- info and metrics ----------------------------------------------------------------------------------------
    def info_row(self, state: LoopState, row: int) -> dict[str, Any]:
        ks = self.kernel_state
        y, j = state.y, self.joints  # (ndarray.item: the cheapest scalar read; this runs every single-env step)
        pe = ks.period_est.item(row)
        return {
            "hip_angle": y.item(row, j[0]),
            "knee_angle": y.item(row, j[1]),
            "ankle_angle": y.item(row, j[2]),
            "excitation_flexor": state.u.item(row, self.flexor),
            "excitation_extensor": state.u.item(row, self.extensor),
            "target_period_s": ks.target.item(row, 0),
            "target_amplitude_rad": ks.target.item(row, 1),
            "period_estimate_s": pe if math.isfinite(pe) else 0.0,  # 0 = unknown
            "amplitude_estimate_rad": ks.amp_est.item(row),
        }

    def info(self, state: LoopState) -> dict[str, np.ndarray]:
        ks = self.kernel_state
        y = state.y
        return {
            "hip_angle": y[:, self.joints[0]].copy(),
            "knee_angle": y[:, self.joints[1]].copy(),
            "ankle_angle": y[:, self.joints[2]].copy(),
            "excitation_flexor": state.u[:, self.flexor].copy(),
            "excitation_extensor": state.u[:, self.extensor].copy(),
            "target_period_s": ks.target[:, 0].copy(),
            "target_amplitude_rad": ks.target[:, 1].copy(),
            "period_estimate_s": np.where(np.isfinite(ks.period_est), ks.period_est, 0.0),
            "amplitude_estimate_rad": ks.amp_est.copy(),
        }

    def episode_metrics(self, row: int, steps: int) -> dict[str, float]:
        """Clinical metrics of the episode so far (hip angle at the control rate, after the warm-up)."""
        return trace_metrics(self.kernel_state.trace[row], steps, self.control_dt, METRICS_WARMUP_S)


class HipSwingV1Task(HipSwingTask):
    """The hip-swing task of ``nms_gym/HipSwing-v1``: the same task on the v1 network (``tasks/hip_swing_v1.toml``)."""

    name = "hip_swing_v1"

    @classmethod
    def default_params(cls) -> HipSwingParams:
        return HipSwingParams.packaged("hip_swing_v1")
