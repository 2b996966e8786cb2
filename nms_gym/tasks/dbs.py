"""Closed-loop deep-brain stimulation: suppress the STN's beta oscillation while keeping the movement, at low energy.

Level 1 of the seed paper's model, the basal-ganglia circuit (:mod:`nms_gym.bg`), runs at a depleted dopamine level
(``dopamine``, 0.1 by default: just past its beta threshold, where beta comes in bursts) and drives the v1 hip swing
through the pattern-sensitive GPi → MLR map (:mod:`nms_gym.upper`): dopamine loss alone makes the swing smaller and
more variable. The agent is the stimulator: each control step it sets the amplitude (activated fraction of the STN)
and the pulse frequency (the closed-loop DBS setting of Krylov et al. 2020, "Reinforcement learning for suppression
of collective activity in oscillatory ensembles", Chaos 30:033126, and Lu et al. 2020, "Application of
reinforcement learning to deep brain stimulation in a computational model of Parkinson's disease", IEEE TNSRE
28:339). It observes an electrode (:data:`OBSERVATIONS`: a window of the band-passed, blanked STN signal behind a
sensing latency, and its RMS) and the limb, never the population rates.

Reward per step (weights from ``dbs.toml``; each term in ``info``; the reward is their sum, in this order)::

    reward_beta     = -w_beta     * min(beta_rms / beta_ref_rms, 2)
    reward_energy   = -w_energy   * amplitude^2 * frequency / energy_ref_hz
    reward_movement = -w_movement * min(|A_est - amplitude_ref| / amplitude_ref, 1)

``beta_rms`` (spikes/s) is the root of the electrode's online beta power now (the moving average, time constant
0.25 s, of the squared 13–30 Hz band-passed, blanked channel-mean STN rate); ``beta_ref_rms`` is its value at the
task's dopamine level without stimulation, ``amplitude_ref`` the hip's peak-to-peak swing when healthy; the energy
term is proportional to the total electrical energy delivered per second at a fixed pulse width (TEED ∝ V² f pw / R,
Koss et al. 2005). ``A_est`` is the hip's peak-to-peak angle over its last measured period
(:mod:`nms_gym.tasks._swing`).

At the end of an episode its metrics (after a 2 s warm-up) go into the last info: mean ``beta_rms``, mean energy,
mean amplitude, the amplitude-weighted mean pulse frequency (NaN when nothing was delivered), and the hip's
clinical metrics (:mod:`nms_gym.metrics`).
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
from ._swing import grown_trace, held_trunk_network, reset_swing, swing_arrays, trace_metrics, update_swing
from .base import ObsEntry, Task, TaskKernels, observation_bounds, register_task_kernels, write_observation

__all__ = ["DBSParams", "DBSTask"]

METRICS_WARMUP_S = 2.0
"""s, start of the episode excluded from the episode metrics (the circuit settles into its beta rhythm) [design]."""
HISTORY_S = 2.5
"""s, longest window of the amplitude estimate [design] (as the hip-swing task)."""
TRACE_CHUNK = 512
"""control steps by which the episode's traces grow."""
MAX_INITIAL_NOISE_RAD = 0.5
"""rad, the largest initial hip/knee perturbation (the knee's range; as the hip-swing task)."""
FALLBACK_PERIOD_S = 1.154
"""s, the span of the amplitude estimate until a period is measured: the rhythm's period at σs 10 (PatternOsc0)."""


@dataclass(frozen=True)
class DBSParams(TomlParams):
    """DBS task parameters (packaged defaults in ``nms_gym/tasks/dbs.toml``)."""

    _toml = ("nms_gym.tasks", "dbs.toml")

    network: str  # packaged network file of nms_gym/loop
    dopamine: float  # 1, the circuit's dopamine level (env kwarg ``dopamine`` overrides it)
    beta_ref_rms: float  # spikes/s, beta RMS without stimulation at that level
    amplitude_ref: float  # rad, healthy hip peak-to-peak swing
    energy_ref_hz: float  # Hz, frequency at which amplitude 1 is energy 1
    w_beta: float
    w_energy: float
    w_movement: float
    mean_tau: float = 2.0  # s
    initial_noise: float = 0.05  # rad

    def __post_init__(self) -> None:
        if not 0.0 <= self.dopamine <= 1.0:
            raise ConfigError(f"DBSParams.dopamine: expected a level in [0, 1], got {self.dopamine!r}")
        for name in ("beta_ref_rms", "amplitude_ref", "energy_ref_hz", "mean_tau"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ConfigError(f"DBSParams.{name}: must be a positive number, got {v!r}")
        for name in ("w_beta", "w_energy", "w_movement", "initial_noise"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ConfigError(f"DBSParams.{name}: must be >= 0, got {v!r}")
        if self.initial_noise > MAX_INITIAL_NOISE_RAD:
            raise ConfigError(f"initial_noise: at most {MAX_INITIAL_NOISE_RAD} rad, got {self.initial_noise}")


N_LFP = 26
"""Samples of the electrode window in the observation (``nms_gym/upper/bg.toml``: 260 ms at 10 ms spacing)."""
OBSERVATIONS: tuple[ObsEntry, ...] = (
    ObsEntry("hip_angle", "rad", np.pi, -1.0, 1.0, "driven hip angle / pi (+ = flexion)"),
    ObsEntry("hip_speed", "rad/s", 10.0, -5.0, 5.0, "hip angular velocity / 10 rad/s"),
    ObsEntry("amplitude_estimate", "rad", 1.0, 0.0, 2.0, "hip peak-to-peak over the last period / 1 rad"),
    ObsEntry("lfp_beta_rms", "spikes/s", 10.0, 0.0, 5.0,
             "RMS of the electrode's band-passed STN signal over the window / 10"),
    *(ObsEntry(f"lfp_{k}", "spikes/s", 10.0, -5.0, 5.0,
               f"electrode sample {k} of {N_LFP} (oldest first, 10 ms apart, newest 20 ms old) / 10")
      for k in range(N_LFP)),
    ObsEntry("prev_dbs_amplitude", "1", 1.0, -1.0, 1.0, "previous normalised action: stimulation amplitude"),
    ObsEntry("prev_dbs_frequency", "1", 1.0, -1.0, 1.0, "previous normalised action: stimulation frequency"),
)  # fmt: skip
# columns of the kernel state's ``bg`` array (the circuit's outputs this step)
BG_BETA_RMS = 0  # spikes/s, the electrode's online beta RMS now (the reward's)
BG_LFP_RMS = 1  # spikes/s, RMS of the electrode window (the observation's, behind the latency)
BG_AMPLITUDE = 2  # 1, stimulation amplitude
BG_FREQUENCY = 3  # Hz, pulse frequency
N_BG = 4
REWARD_TERMS = ("reward_beta", "reward_energy", "reward_movement")
_OBS_SCALE, _OBS_LOW32, _OBS_HIGH32 = observation_bounds(OBSERVATIONS)
_OBS_LOW = _OBS_LOW32.astype(np.float64)
_OBS_HIGH = _OBS_HIGH32.astype(np.float64)
N_OBS = len(OBSERVATIONS)


@structref.register
class DBSStateType(StructType):
    """numba type of :class:`DBSKernelState`."""


@declare_struct(DBSStateType)
class DBSKernelState(KernelStruct):
    """The per-row arrays of the DBS task (leading axis n).

    Attributes:
        dt: control period (s); alpha: running-mean factor; hist, pos, filled, mean, prev, last_cross, period_est,
            amp_est: the hip's swing estimates (:func:`nms_gym.tasks._swing.update_swing`).
        bg: (n, N_BG) the circuit's outputs this step, columns ``BG_*`` (written by
            :meth:`DBSTask.take_upper_outputs`).
        lfp: (n, N_LFP) the electrode window (spikes/s, oldest first).
        refs: (4,) beta_ref_rms, amplitude_ref, energy_ref_hz, warm-up (s).
        weights: (3,) w_beta, w_energy, w_movement.
        rows: (2,) int64 state rows of the hip angle and speed.
        energy: (n,) this step's stimulation energy, amplitude² · frequency / energy_ref_hz.
        sums: (n, 5) after the warm-up: Σ beta_rms, Σ energy, Σ amplitude, Σ amplitude·frequency, count.
        trace: (n, capacity) the episode's hip angle at the control steps (rad).
    """

    _fields = ("dt", "alpha", "hist", "pos", "filled", "mean", "prev", "last_cross", "period_est", "amp_est", "bg",
               "lfp", "refs", "weights", "rows", "energy", "sums", "trace")  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _step(ks, st, action, prev_action, steps, terms, code):
    """The hip estimates, the reward terms, the episode sums and trace; no own termination."""
    y, t = st.y, st.t
    bg, refs, w, sums, trace = ks.bg, ks.refs, ks.weights, ks.sums, ks.trace
    hip_row = ks.rows[0]
    cap = trace.shape[1] - 1
    for i in range(y.shape[0]):
        hip = y[i, hip_row]
        update_swing(i, hip, t[i], ks.dt, ks.alpha, ks.hist, ks.pos, ks.filled, ks.mean, ks.prev, ks.last_cross,
                     ks.period_est, ks.amp_est, FALLBACK_PERIOD_S)  # fmt: skip
        amp, freq = bg[i, BG_AMPLITUDE], bg[i, BG_FREQUENCY]
        energy = amp * amp * freq / refs[2]
        ks.energy[i] = energy
        terms[i, 0] = -w[0] * min(bg[i, BG_BETA_RMS] / refs[0], 2.0)
        terms[i, 1] = -w[1] * energy
        terms[i, 2] = -w[2] * min(abs(ks.amp_est[i] - refs[1]) / refs[1], 1.0)
        if t[i] >= refs[3]:
            sums[i, 0] += bg[i, BG_BETA_RMS]
            sums[i, 1] += energy
            sums[i, 2] += amp
            sums[i, 3] += amp * freq  # amplitude-weighted: the frequency of the pulses delivered
            sums[i, 4] += 1.0
        trace[i, min(steps[i], cap)] = hip


@nb.njit(cache=True, error_model="numpy")
def _observe(ks, st, prev_action, out):
    """Observation rows (n, N_OBS), in ``OBSERVATIONS`` order, normalised into the float32 array ``out``."""
    y, bg, rows = st.y, ks.bg, ks.rows
    row = np.empty(N_OBS)
    for i in range(y.shape[0]):
        row[0] = y[i, rows[0]]
        row[1] = y[i, rows[1]]
        row[2] = ks.amp_est[i]
        row[3] = bg[i, BG_LFP_RMS]
        for k in range(N_LFP):
            row[4 + k] = ks.lfp[i, k]
        row[4 + N_LFP] = prev_action[i, 0]
        row[5 + N_LFP] = prev_action[i, 1]
        write_observation(row, _OBS_SCALE, _OBS_LOW, _OBS_HIGH, out, i)


register_task_kernels(DBSKernelState, TaskKernels(step=_step, observe=_observe))


class DBSTask(Task):
    """Closed-loop deep-brain stimulation of the basal ganglia driving the hip swing (see the module docstring)."""

    name = "dbs"
    Params = DBSParams
    observations = OBSERVATIONS
    reward_terms = REWARD_TERMS
    upper_controller = "bg"
    upper_inputs = "dbs"

    @classmethod
    def loop_config(cls, params: DBSParams) -> LoopConfig:
        return held_trunk_network(params.network)

    def __init__(self, params: DBSParams, loop, n: int, control_dt: float, episode_steps: int | None = None):
        super().__init__(params, loop, n, control_dt, episode_steps)
        if loop.n_cpg < 1:
            raise ConfigError("dbs: the network needs at least one CPG (the driven hip's)")
        leg = loop.config.cpgs[0].joint.split("_", 1)[0]
        self.joints = [layout.dof_index(f"{leg}_{j}") for j in ("hip", "knee")]
        p = params
        self.kernel_state = DBSKernelState(
            **swing_arrays(n, control_dt, p.mean_tau, HISTORY_S, episode_steps, TRACE_CHUNK),
            bg=np.zeros((n, N_BG)),
            lfp=np.zeros((n, N_LFP)),
            refs=np.array([p.beta_ref_rms, p.amplitude_ref, p.energy_ref_hz, METRICS_WARMUP_S]),
            weights=np.array([p.w_beta, p.w_energy, p.w_movement]),
            rows=np.array([self.joints[0], layout.QDOT.start + self.joints[0]], dtype=np.int64),
            energy=np.zeros(n),
            sums=np.zeros((n, 5)),
        )
        self.step_capacity = self.kernel_state.trace.shape[1] - 1

    def reset_rows(self, rows: np.ndarray, rngs: list[np.random.Generator], state: LoopState) -> None:
        p, ks = self.params, self.kernel_state
        for i, rng in zip(rows, rngs, strict=True):
            state.y[i, self.joints] += rng.uniform(-p.initial_noise, p.initial_noise, 2)
        reset_swing(ks, rows, state.y[rows, self.joints[0]])
        ks.bg[rows] = 0.0
        ks.lfp[rows] = 0.0
        ks.energy[rows] = 0.0
        ks.sums[rows] = 0.0

    def take_upper_outputs(self, outputs: dict[str, np.ndarray]) -> None:
        ks = self.kernel_state
        if outputs["lfp_window"].shape[1] != N_LFP:
            raise ConfigError(f"dbs: the controller's electrode window has {outputs['lfp_window'].shape[1]} "
                              f"samples, the observation {N_LFP} (nms_gym/upper/bg.toml lfp_window_s, "
                              "lfp_spacing_s)")  # fmt: skip
        ks.bg[:, BG_BETA_RMS] = np.sqrt(outputs["beta_power"])
        ks.bg[:, BG_LFP_RMS] = np.sqrt(outputs["lfp_power"])
        ks.bg[:, BG_AMPLITUDE] = outputs["dbs_amplitude"]
        ks.bg[:, BG_FREQUENCY] = outputs["dbs_frequency"]
        ks.lfp[:] = outputs["lfp_window"]

    def before_step(self, max_steps: int) -> None:
        self.kernel_state = grown_trace(self.kernel_state, max_steps, TRACE_CHUNK)
        self.step_capacity = self.kernel_state.trace.shape[1] - 1

    def observe(self, state: LoopState, prev_action: np.ndarray, out: np.ndarray) -> None:
        _observe(self.kernel_state, state, prev_action, out)

    def activity(self) -> np.ndarray:
        return np.clip(self.kernel_state.amp_est / 2.0, 0.0, 1.0)

    def info_row(self, state: LoopState, row: int) -> dict[str, Any]:
        ks = self.kernel_state
        return {
            "hip_angle": state.y.item(row, self.joints[0]),
            "amplitude_estimate_rad": ks.amp_est.item(row),
            "beta_rms": ks.bg.item(row, BG_BETA_RMS),
            "lfp_beta_rms": ks.bg.item(row, BG_LFP_RMS),
            "stimulation_energy": ks.energy.item(row),
        }

    def info(self, state: LoopState) -> dict[str, np.ndarray]:
        ks = self.kernel_state
        return {
            "hip_angle": state.y[:, self.joints[0]].copy(),
            "amplitude_estimate_rad": ks.amp_est.copy(),
            "beta_rms": ks.bg[:, BG_BETA_RMS].copy(),
            "lfp_beta_rms": ks.bg[:, BG_LFP_RMS].copy(),
            "stimulation_energy": ks.energy.copy(),
        }

    def episode_metrics(self, row: int, steps: int) -> dict[str, float]:
        """After the warm-up: mean beta RMS (spikes/s), energy, stimulation amplitude, the amplitude-weighted mean
        pulse frequency (Hz; NaN if nothing was delivered), and the hip's clinical metrics."""
        s = self.kernel_state.sums[row]
        count = s[4]
        mean = s[:4] / count if count > 0 else np.full(4, np.nan)
        hip = trace_metrics(self.kernel_state.trace[row], steps, self.control_dt, METRICS_WARMUP_S)
        return {
            "beta_rms": float(mean[0]),
            "stimulation_energy": float(mean[1]),
            "dbs_amplitude": float(mean[2]),
            "dbs_frequency_hz": float(s[3] / s[2]) if s[2] > 0 else float("nan"),
            **hip,
        }
