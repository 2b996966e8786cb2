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

import numba as nb
import numpy as np

from .._config import ConfigError, TomlParams
from .._structs import struct_class
from ..body import layout
from ..loop import LoopConfig, LoopState
from ._swing import grown_trace, held_trunk_network, reset_swing, swing_arrays, trace_metrics, update_swing
from .base import InfoEntry, ObsEntry, Task, TaskKernels, field_index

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
    ObsEntry("hip_angle", "rad", np.pi, -1.0, 1.0, "driven hip angle / pi (+ = flexion)", info="hip_angle"),
    ObsEntry("hip_speed", "rad/s", 10.0, -5.0, 5.0, "hip angular velocity / 10 rad/s"),
    ObsEntry("amplitude_estimate", "rad", 1.0, 0.0, 2.0, "hip peak-to-peak over the last period / 1 rad",
             info="amplitude_estimate_rad"),
    ObsEntry("lfp_beta_rms", "spikes/s", 10.0, 0.0, 5.0,
             "RMS of the electrode's band-passed STN signal over the window / 10", info="lfp_beta_rms"),
    *(ObsEntry(f"lfp_{k}", "spikes/s", 10.0, -5.0, 5.0,
               f"electrode sample {k} of {N_LFP} (oldest first, 10 ms apart, newest 20 ms old) / 10")
      for k in range(N_LFP)),
    ObsEntry("prev_dbs_amplitude", "1", 1.0, -1.0, 1.0, "previous normalised action: stimulation amplitude"),
    ObsEntry("prev_dbs_frequency", "1", 1.0, -1.0, 1.0, "previous normalised action: stimulation frequency"),
)  # fmt: skip
INFOS: tuple[InfoEntry, ...] = (
    InfoEntry("beta_rms", "spikes/s", "the electrode's online beta RMS now (the reward's, no latency)"),
    InfoEntry("stimulation_energy", "1", "this step's amplitude² · frequency / energy_ref_hz (the reward's)"),
)
REWARD_TERMS = ("reward_beta", "reward_energy", "reward_movement")
OBS = field_index(OBSERVATIONS)  # the kernels' column names
INFO = field_index(INFOS)
TERM = field_index(REWARD_TERMS)
SUMS = field_index(("beta_rms", "energy", "amplitude", "amplitude_frequency", "count"))  # ``sums`` columns
N_OBS = len(OBSERVATIONS)

DBSKernelState = struct_class("DBSKernelState", (
    "dt", "alpha", "hist", "pos", "filled", "mean", "prev", "last_cross", "period_est", "amp_est", "beta_rms",
    "lfp_rms", "amplitude", "frequency", "lfp", "beta_ref_rms", "amplitude_ref", "energy_ref_hz", "warmup_s",
    "w_beta", "w_energy", "w_movement", "hip", "energy", "sums", "trace"), __name__, """The per-row arrays of the
    DBS task (leading axis n).

    Attributes:
        dt: control period (s); alpha: running-mean factor; hist, pos, filled, mean, prev, last_cross, period_est,
            amp_est: the hip's swing estimates (:func:`nms_gym.tasks._swing.update_swing`).
        beta_rms, lfp_rms, amplitude, frequency: (n,) the circuit's outputs this step (written by
            :meth:`DBSTask.take_upper_outputs`): the electrode's online beta RMS now and its window's RMS (spikes/s),
            the stimulation amplitude (1) and pulse frequency (Hz).
        lfp: (n, N_LFP) the electrode window (spikes/s, oldest first).
        beta_ref_rms, amplitude_ref, energy_ref_hz, warmup_s, w_beta, w_energy, w_movement: the task's parameters.
        hip: the hip angle's state row (its speed: + ``layout.QDOT.start``).
        energy: (n,) this step's stimulation energy, amplitude² · frequency / energy_ref_hz.
        sums: (n, 5) after the warm-up, columns ``SUMS``: Σ beta_rms, Σ energy, Σ amplitude, Σ amplitude·frequency,
            count.
        trace: (n, capacity) the episode's hip angle at the control steps (rad).""")


@nb.njit(cache=True, error_model="numpy")
def _step(ks, st, i, action, prev_action, steps, terms):
    """Row ``i``: the hip estimates, the reward terms, the episode sums and trace; no own termination."""
    t = st.t[i]
    hip = st.y[i, ks.hip]
    update_swing(i, hip, t, ks.dt, ks.alpha, ks.hist, ks.pos, ks.filled, ks.mean, ks.prev, ks.last_cross,
                 ks.period_est, ks.amp_est, FALLBACK_PERIOD_S)  # fmt: skip
    amp, freq, beta = ks.amplitude[i], ks.frequency[i], ks.beta_rms[i]
    energy = amp * amp * freq / ks.energy_ref_hz
    ks.energy[i] = energy
    terms[i, TERM.reward_beta] = -ks.w_beta * min(beta / ks.beta_ref_rms, 2.0)
    terms[i, TERM.reward_energy] = -ks.w_energy * energy
    terms[i, TERM.reward_movement] = -ks.w_movement * min(abs(ks.amp_est[i] - ks.amplitude_ref) / ks.amplitude_ref,
                                                          1.0)  # fmt: skip
    if t >= ks.warmup_s:
        sums = ks.sums
        sums[i, SUMS.beta_rms] += beta
        sums[i, SUMS.energy] += energy
        sums[i, SUMS.amplitude] += amp
        sums[i, SUMS.amplitude_frequency] += amp * freq  # amplitude-weighted: the frequency of the pulses delivered
        sums[i, SUMS.count] += 1.0
    ks.trace[i, min(steps[i], ks.trace.shape[1] - 1)] = hip
    return 0


@nb.njit(cache=True, error_model="numpy")
def _observe(ks, st, i, prev_action, obs, info):
    """Row ``i``'s observations (``OBSERVATIONS``) and info (``INFOS``), physical units."""
    obs[i, OBS.hip_angle] = st.y[i, ks.hip]
    obs[i, OBS.hip_speed] = st.y[i, layout.QDOT.start + ks.hip]
    obs[i, OBS.amplitude_estimate] = ks.amp_est[i]
    obs[i, OBS.lfp_beta_rms] = ks.lfp_rms[i]
    for k in range(N_LFP):
        obs[i, OBS.lfp_0 + k] = ks.lfp[i, k]
    obs[i, OBS.prev_dbs_amplitude] = prev_action[i, 0]
    obs[i, OBS.prev_dbs_frequency] = prev_action[i, 1]
    info[i, INFO.beta_rms] = ks.beta_rms[i]
    info[i, INFO.stimulation_energy] = ks.energy[i]


class DBSTask(Task):
    """Closed-loop deep-brain stimulation of the basal ganglia driving the hip swing (see the module docstring)."""

    name = "dbs"
    Params = DBSParams
    observations = OBSERVATIONS
    infos = INFOS
    reward_terms = REWARD_TERMS
    kernels = TaskKernels(step=_step, observe=_observe)
    kernel_state_class = DBSKernelState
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
            beta_rms=np.zeros(n), lfp_rms=np.zeros(n), amplitude=np.zeros(n), frequency=np.zeros(n),
            lfp=np.zeros((n, N_LFP)),
            beta_ref_rms=p.beta_ref_rms, amplitude_ref=p.amplitude_ref, energy_ref_hz=p.energy_ref_hz,
            warmup_s=METRICS_WARMUP_S, w_beta=p.w_beta, w_energy=p.w_energy, w_movement=p.w_movement,
            hip=self.joints[0],
            energy=np.zeros(n),
            sums=np.zeros((n, 5)),
        )  # fmt: skip
        self.step_capacity = self.kernel_state.trace.shape[1] - 1

    def reset_rows(self, rows: np.ndarray, rngs: list[np.random.Generator], state: LoopState) -> None:
        p, ks = self.params, self.kernel_state
        for i, rng in zip(rows, rngs, strict=True):
            state.y[i, self.joints] += rng.uniform(-p.initial_noise, p.initial_noise, 2)
        reset_swing(ks, rows, state.y[rows, self.joints[0]])
        for a in (ks.beta_rms, ks.lfp_rms, ks.amplitude, ks.frequency):
            a[rows] = 0.0
        ks.lfp[rows] = 0.0
        ks.energy[rows] = 0.0
        ks.sums[rows] = 0.0

    def take_upper_outputs(self, outputs: dict[str, np.ndarray]) -> None:
        ks = self.kernel_state
        if outputs["lfp_window"].shape[1] != N_LFP:
            raise ConfigError(f"dbs: the controller's electrode window has {outputs['lfp_window'].shape[1]} "
                              f"samples, the observation {N_LFP} (nms_gym/upper/bg.toml lfp_window_s, "
                              "lfp_spacing_s)")  # fmt: skip
        ks.beta_rms[:] = np.sqrt(outputs["beta_power"])
        ks.lfp_rms[:] = np.sqrt(outputs["lfp_power"])
        ks.amplitude[:] = outputs["dbs_amplitude"]
        ks.frequency[:] = outputs["dbs_frequency"]
        ks.lfp[:] = outputs["lfp_window"]

    def before_step(self, max_steps: int) -> None:
        self.kernel_state = grown_trace(self.kernel_state, max_steps, TRACE_CHUNK)
        self.step_capacity = self.kernel_state.trace.shape[1] - 1

    def activity(self) -> np.ndarray:
        return np.clip(self.kernel_state.amp_est / 2.0, 0.0, 1.0)

    def episode_metrics(self, row: int, steps: int) -> dict[str, float]:
        """After the warm-up: mean beta RMS (spikes/s), energy, stimulation amplitude, the amplitude-weighted mean
        pulse frequency (Hz; NaN if nothing was delivered), and the hip's clinical metrics."""
        s = self.kernel_state.sums[row]
        count = s[SUMS.count]
        mean = s[:4] / count if count > 0 else np.full(4, np.nan)
        hip = trace_metrics(self.kernel_state.trace[row], steps, self.control_dt, METRICS_WARMUP_S)
        return {
            "beta_rms": float(mean[SUMS.beta_rms]),
            "stimulation_energy": float(mean[SUMS.energy]),
            "dbs_amplitude": float(mean[SUMS.amplitude]),
            "dbs_frequency_hz": float(s[SUMS.amplitude_frequency] / s[SUMS.amplitude]) if s[SUMS.amplitude] > 0
            else float("nan"),
            **hip,
        }
