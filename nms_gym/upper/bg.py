"""The basal-ganglia circuit as an env's upper controller (see :mod:`nms_gym.upper`).

Per control step and row: the agent's physical action goes to the circuit — as the cortical drive of each channel
(``inputs="cortex"``) or as the STN stimulator's amplitude and frequency (``inputs="dbs"``, cortex tonic) — the circuit
advances one control period (:meth:`nms_gym.bg.BGCircuit.step`, ``dt`` steps), and the locomotor channel's (0) GPi
rate averaged over the period, with the amplitude of its beta pattern, becomes the CPG command
``[i_inj, σs, α_MLR, θ_MLR]`` (:func:`nms_gym.bg.mlr_command_from_gpi`).

The electrode: each step's channel-mean STN somatic rate, held for ``blank_s`` from each stimulation pulse (artefact
blanking), is band-passed (13–30 Hz); the online beta power is the moving average of its square ((spikes/s)²), and a
ring of its samples gives the observation's window (``lfp_window_s`` at ``lfp_spacing_s``, ending ``lfp_latency_s``
before the observation) and the window's mean square. No population rate reaches a DBS observation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

from .._config import ConfigError, TomlParams
from ..bg import BGCircuit, BGParams, MLRMapParams, mlr_command_from_gpi
from ..tasks.base import ActionField, ObsEntry, map_actions

__all__ = ["BG_INPUTS", "BGController", "BGControllerParams"]

BG_INPUTS = ("cortex", "dbs")
"""What the agent's action drives: the cortical rates of the channels, or the STN stimulator."""
RATE_SCALE = 100.0
"""spikes/s, the scale of the observed rates (GPi ~70, STN ~20 healthy; up to ~300 in deep beta) [design]."""


@dataclass(frozen=True)
class BGControllerParams(TomlParams):
    """How an env runs the circuit (packaged defaults: ``nms_gym/upper/bg.toml``)."""

    _toml = ("nms_gym.upper", "bg.toml")

    dt: float  # s, the circuit's integration step
    beta_band_hz: tuple[float, float]  # Hz, band of the online STN power
    beta_tau_s: float  # s, its moving-average time constant
    cortex_range: tuple[float, float]  # spikes/s, cortical drive of a channel at action -1 .. +1
    dbs_amplitude_range: tuple[float, float]  # 1, activated STN fraction per pulse at action -1 .. +1
    dbs_frequency_range: tuple[float, float]  # Hz, pulse rate at action -1 .. +1
    lfp_window_s: float  # s, span of the electrode window an observation shows
    lfp_spacing_s: float  # s, spacing of the window's samples
    lfp_latency_s: float  # s, sensing latency: the window ends this long before the observation
    blank_s: float  # s, artefact blanking after each pulse (sample and hold)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and 0.0 < self.dt <= 0.002):
            raise ConfigError(f"BGControllerParams.dt: expected 0 < dt <= 0.002 s, got {self.dt!r}")
        if not (math.isfinite(self.beta_tau_s) and self.beta_tau_s > 0.0):
            raise ConfigError(f"BGControllerParams.beta_tau_s: expected a positive time, got {self.beta_tau_s!r}")
        limits = (("beta_band_hz", 0.0, 0.5 / self.dt), ("cortex_range", 0.0, 1000.0),
                  ("dbs_amplitude_range", 0.0, 1.0), ("dbs_frequency_range", 0.0, 1000.0))  # fmt: skip
        for name, lo_min, hi_max in limits:
            lo, hi = getattr(self, name)
            if not (lo_min <= lo < hi <= hi_max):
                raise ConfigError(f"BGControllerParams.{name}: expected {lo_min:g} <= low < high <= {hi_max:g}, "
                                  f"got {[lo, hi]}")  # fmt: skip
        for name, lo, hi in (("lfp_window_s", self.dt, 2.0), ("lfp_spacing_s", self.dt, 0.1),
                             ("lfp_latency_s", 0.0, 1.0), ("blank_s", 0.0, 0.005)):  # fmt: skip
            v = getattr(self, name)
            steps = v / self.dt
            if not (math.isfinite(v) and lo <= v <= hi and abs(steps - round(steps)) < 1e-6):
                raise ConfigError(f"BGControllerParams.{name}: expected a whole number of dt = {self.dt:g} s in "
                                  f"[{lo:g}, {hi:g}] s, got {v!r}")  # fmt: skip
        if round(self.lfp_window_s / self.dt) % round(self.lfp_spacing_s / self.dt):
            raise ConfigError(f"BGControllerParams.lfp_spacing_s: must divide lfp_window_s = {self.lfp_window_s!r} s, "
                              f"got {self.lfp_spacing_s!r}")  # fmt: skip


def _as_dopamine(dopamine: Any) -> float:
    ok = isinstance(dopamine, int | float | np.floating | np.integer) and not isinstance(dopamine, bool)
    if not (ok and math.isfinite(dopamine) and 0.0 <= dopamine <= 1.0):
        raise ValueError(f"dopamine: expected a number in [0, 1] (1 = healthy, 0 = fully depleted), got {dopamine!r}")
    return float(dopamine)


@nb.njit(cache=True)
def _command_out(gpi_cn, beta_cn, mlr, gpi, command, cpg_command, cmd_low, cmd_half, normalised, normalise):
    """The locomotor channel's GPi (row 0 of ``gpi_cn`` (n_ch, n), its beta power row 0 of ``beta_cn``) → the command
    (n, 4) by the GPi → MLR map (``mlr`` (7, 4): ref, scale, neutral, gain, low, high, pattern-gain rows), given to
    every CPG of ``cpg_command`` (n, n_cpg, 4); ``gpi`` (n, n_ch) keeps the rates; if ``normalise``, ``normalised``
    (n, 4) = the command in [-1, 1] units."""
    n_ch, n = gpi_cn.shape
    for i in range(n):
        for c in range(n_ch):
            gpi[i, c] = gpi_cn[c, i]
        g = (gpi_cn[0, i] + mlr[6, 0] * np.sqrt(2.0 * beta_cn[0, i]) - mlr[0, 0]) / mlr[1, 0]
        for k in range(4):
            v = min(max(mlr[2, k] + mlr[3, k] * g, mlr[4, k]), mlr[5, k])
            command[i, k] = v
            for q in range(cpg_command.shape[1]):
                cpg_command[i, q, k] = v
            if normalise:
                normalised[i, k] = (v - cmd_low[k]) / cmd_half[k] - 1.0


@nb.njit(cache=True)
def _sense_window(sense, ring, pos, lag, spacing, window, power):
    """Push this period's electrode samples ``sense`` (n_sub, n) into each row's ring ``ring`` (n, L) from slot
    ``pos``; write the window — ``K = window.shape[1]`` samples ``spacing`` apart, the newest ``lag`` samples before
    the newest pushed — into ``window`` (n, K) and the mean square of every sample over the window's span (the
    ``K · spacing`` samples up to the newest one shown) into ``power`` (n,). Returns the next slot."""
    n_sub, n = sense.shape
    L = ring.shape[1]
    k_n = window.shape[1]
    span = k_n * spacing
    for i in range(n):
        q = pos
        for k in range(n_sub):
            ring[i, q] = sense[k, i]
            q = q + 1 if q + 1 < L else 0
        newest = (q - 1 - lag) % L
        acc = 0.0
        for j in range(span):
            v = ring[i, (newest - j) % L]
            acc += v * v
        power[i] = acc / span
        for m in range(k_n):
            window[i, k_n - 1 - m] = ring[i, (newest - m * spacing) % L]
    return (pos + n_sub) % L


@nb.njit(cache=True)
def _observe_bg(gpi, soma_cn, power, dopamine, scale, low, high, out):
    """The controller's observations (n, 5) into ``out`` (float32): GPi of channels 0 and 1, channel-mean STN, beta
    RMS, dopamine, each / scale and clipped."""
    n_ch = soma_cn.shape[0]
    row = np.empty(5)
    for i in range(out.shape[0]):
        stn = 0.0
        for c in range(n_ch):
            stn += soma_cn[c, i]
        row[0] = gpi[i, 0]
        row[1] = gpi[i, 1 % n_ch]
        row[2] = stn / n_ch
        row[3] = np.sqrt(power[i])
        row[4] = dopamine[i]
        for k in range(5):
            out[i, k] = np.float32(min(max(row[k] / scale[k], low[k]), high[k]))


class BGController:
    """``n`` basal-ganglia circuits between the agent and the CPGs of ``n`` env rows.

    Args:
        n: rows.
        control_dt: control period (s); a multiple of ``params.dt``.
        dopamine: every row's dopamine level in [0, 1] (1 = healthy).
        inputs: ``"cortex"`` (the action is each channel's cortical rate) or ``"dbs"`` (amplitude and frequency of
            STN stimulation; the cortex stays tonic).
        params: how the circuit is run (default ``nms_gym/upper/bg.toml``).
        bg_params: the circuit's constants (default ``nms_gym/bg/bg.toml``; its ``dopamine`` is replaced).
        mlr_map: the GPi → command map (default ``bg.toml [mlr_map]``).

    Attributes:
        circuit: the batched :class:`~nms_gym.bg.BGCircuit` (per-row noise streams, online beta power).
        action_fields: the agent's action table.
        observations: what the controller adds to a task's observation (:meth:`observe`).
        gpi: (n, n_channels) GPi rates of the last period (spikes/s); ``command``: (n, 4) the last CPG command.
    """

    def __init__(
        self,
        n: int,
        control_dt: float,
        dopamine: float = 1.0,
        inputs: str = "cortex",
        params: BGControllerParams | None = None,
        bg_params: BGParams | None = None,
        mlr_map: MLRMapParams | None = None,
    ):
        if inputs not in BG_INPUTS:
            raise ValueError(f"inputs: expected one of {list(BG_INPUTS)}, got {inputs!r}")
        self.n = n
        self.inputs = inputs
        self.params = BGControllerParams.default() if params is None else params
        self.dopamine = _as_dopamine(dopamine)
        base = BGParams.default() if bg_params is None else bg_params
        self.bg_params = base.replace(dopamine=self.dopamine)
        self.mlr_map = MLRMapParams.default() if mlr_map is None else mlr_map
        p = self.params
        steps = control_dt / p.dt
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ValueError(f"control_dt: must be a multiple of the basal ganglia's step {p.dt} s, got {control_dt}")
        self.circuit = BGCircuit(self.bg_params, n_envs=n, dt=p.dt, control_dt=control_dt, seed=0,
                                 noise_streams="per_env", band=p.beta_band_hz, band_tau=p.beta_tau_s,
                                 blank_s=p.blank_s)  # fmt: skip
        # the electrode: a ring of the band-passed, blanked samples long enough for the window behind the latency
        self._lfp_spacing = round(p.lfp_spacing_s / p.dt)
        self._lfp_lag = round(p.lfp_latency_s / p.dt)
        k_lfp = round(p.lfp_window_s / p.lfp_spacing_s)
        self._lfp_ring = np.zeros((n, k_lfp * self._lfp_spacing + self._lfp_lag + self.circuit.n_sub))
        self._lfp_pos = 0
        self.lfp_window = np.zeros((n, k_lfp))
        self.lfp_power = np.zeros(n)
        n_ch = self.bg_params.n_channels
        tonic = self.bg_params.cortex_rate
        if inputs == "cortex":
            lo, hi = p.cortex_range
            if not lo <= tonic <= hi:
                raise ConfigError(f"cortex_range: must contain the tonic cortical rate {tonic}, got {[lo, hi]}")
            self.action_fields = tuple(
                ActionField(f"cortex_{c}", "spikes/s", lo, hi, tonic,
                            f"cortical drive of BG channel {c} ({'locomotion' if c == 0 else 'competing action'})")
                for c in range(n_ch)
            )  # fmt: skip
        else:
            self.action_fields = (
                ActionField("dbs_amplitude", "1", *p.dbs_amplitude_range, p.dbs_amplitude_range[0],
                            "activated fraction of the STN per pulse (0 = off)"),
                ActionField("dbs_frequency", "Hz", *p.dbs_frequency_range, 130.0, "STN stimulation pulse rate"),
            )  # fmt: skip
        self.observations: tuple[ObsEntry, ...] = (
            ObsEntry("GPi_locomotion", "spikes/s", RATE_SCALE, 0.0, 5.0, "GPi rate of the locomotor channel / 100"),
            ObsEntry("GPi_other", "spikes/s", RATE_SCALE, 0.0, 5.0, "GPi rate of the competing channel / 100"),
            ObsEntry("STN", "spikes/s", RATE_SCALE, 0.0, 5.0, "channel-mean STN somatic rate / 100"),
            ObsEntry("beta_rms", "spikes/s", 10.0, 0.0, 20.0, "RMS of the 13-30 Hz band-passed STN rate / 10"),
            ObsEntry("dopamine", "1", 1.0, 0.0, 1.0, "dopamine level (1 = healthy)"),
        )
        self._obs_scale = np.array([o.scale for o in self.observations])
        self._obs_low = np.array([o.low for o in self.observations])
        self._obs_high = np.array([o.high for o in self.observations])
        self.gpi = np.zeros((n, n_ch))
        self.command = np.zeros((n, 4))
        self._dbs = np.zeros((n, 2))
        self._cortex = np.full((1, n_ch, n), tonic)  # the circuit's layout: (1, channels, rows)
        self._amp = np.zeros(n)
        self._freq = np.zeros(n)
        m = self.mlr_map
        self._mlr = np.stack([np.full(4, m.gpi_ref), np.full(4, m.gpi_scale), m.neutral, m.gain, m.low, m.high,
                              np.full(4, m.pattern_gain)])  # fmt: skip
        fields = self.action_fields
        self._low = np.array([f.low for f in fields])
        self._half = 0.5 * (np.array([f.high for f in fields]) - self._low)
        self.neutral_action = np.array([(f.neutral - f.low) / h - 1.0 for f, h in zip(fields, self._half, strict=True)])
        self._dop = np.full(n, self.dopamine)

    def to_normalised(self, physical: np.ndarray) -> np.ndarray:
        """Physical inputs (..., A) → normalised actions in the agent's units (no clipping)."""
        return (np.asarray(physical, dtype=np.float64) - self._low) / self._half - 1.0

    # ------------------------------------------------------------------------------------------------------------
    def reset_rows(self, rows: np.ndarray, rngs: list[np.random.Generator]) -> np.ndarray:
        """Start ``rows`` at the circuit's equilibrium (tonic cortex, no stimulation), each row's noise stream seeded
        from its generator (one draw). Returns the rows' CPG command at the equilibrium, (len(rows), 4)."""
        seeds = np.array([int(rng.integers(0, 2**63)) for rng in rngs], dtype=np.int64)
        gpi = self.circuit.reset(envs=rows, noise_seeds=seeds)
        self.gpi[rows] = gpi[rows]
        self._lfp_ring[rows] = 0.0
        self.lfp_window[rows] = 0.0
        self.lfp_power[rows] = 0.0
        self._dbs[rows] = 0.0
        if self.inputs == "dbs":
            self._dbs[rows, 1] = self.action_fields[1].neutral
        self.command[rows] = mlr_command_from_gpi(self.gpi[rows, 0], self.mlr_map)
        return self.command[rows]

    def step(
        self,
        action: np.ndarray,
        clipped: np.ndarray,
        physical: np.ndarray,
        steps: np.ndarray,
        cpg_command: np.ndarray,
        normalised: np.ndarray | None = None,
        command_low: np.ndarray | None = None,
        command_half: np.ndarray | None = None,
    ) -> int:
        """One control period of every row (two compiled calls around the circuit's): the normalised action (n, A)
        is clipped into ``clipped``, mapped to the physical inputs ``physical`` (the :attr:`action_fields`), and the
        step counted in ``steps``; the circuit advances; the locomotor channel's mean GPi rate sets the command
        (:func:`~nms_gym.bg.mlr_command_from_gpi`, in :attr:`command`), written to every CPG of ``cpg_command`` (n,
        n_cpg, 4) and, if ``normalised`` is given, in [-1, 1] units of ``command_low`` / ``command_half``. Returns -1,
        or the first row with a non-finite action (nothing then advances)."""
        bad = map_actions(action, clipped, self._low, self._half, physical, steps)
        if bad >= 0:
            return bad
        if self.inputs == "cortex":
            self._cortex[0] = physical.T
            gpi = self.circuit.advance_unchecked(self._cortex)
        else:
            self._dbs[:] = physical
            self._amp[:] = physical[:, 0]
            self._freq[:] = physical[:, 1]
            gpi = self.circuit.advance_unchecked(self._cortex, self._amp, self._freq)
        self._lfp_pos = _sense_window(self.circuit.sensed_view, self._lfp_ring, self._lfp_pos, self._lfp_lag,
                                      self._lfp_spacing, self.lfp_window, self.lfp_power)  # fmt: skip
        norm = normalised is not None
        _command_out(gpi, self.circuit.gpi_beta_view, self._mlr, self.gpi, self.command, cpg_command,
                     command_low if norm else self._low, command_half if norm else self._half,
                     normalised if norm else self.command, norm)  # fmt: skip
        return -1

    # ------------------------------------------------------------------------------------------------------------
    def outputs(self) -> dict[str, np.ndarray]:
        """Per-row outputs (physical units): ``gpi`` (n, n_ch), ``stn`` (n,) the channel-mean STN somatic rate,
        ``beta_power`` (n,) in (spikes/s)² (the electrode's band power now), ``lfp_window`` (n, K) the electrode's
        band-passed samples behind the sensing latency (spikes/s), ``lfp_power`` (n,) their mean square over the
        window, ``gpi_beta_power`` (n,) the locomotor channel's GPi beta power, ``dopamine``, ``dbs_amplitude``,
        ``dbs_frequency`` (n,)."""
        return {
            "gpi": self.gpi.copy(),
            "stn": self.circuit.stn_rate,
            "beta_power": self.circuit.band_power,
            "lfp_window": self.lfp_window.copy(),
            "lfp_power": self.lfp_power.copy(),
            "gpi_beta_power": self.circuit.gpi_beta_power[:, 0],
            "dopamine": self.circuit.dopamine,
            "dbs_amplitude": self._dbs[:, 0].copy(),
            "dbs_frequency": self._dbs[:, 1].copy(),
        }

    def observe(self, out: np.ndarray) -> None:
        """Write :attr:`observations` into ``out`` (n, len(observations)) float32 (one compiled call)."""
        c = self.circuit
        _observe_bg(self.gpi, c.stn_somatic, c.band_power_view, self._dop, self._obs_scale, self._obs_low,
                    self._obs_high, out)  # fmt: skip

    def info(self) -> dict[str, np.ndarray]:
        """Info entries of every row: ``bg_gpi`` (n, n_ch), ``bg_stn``, ``bg_beta_power``, ``bg_dopamine`` and, when
        stimulating, ``dbs_amplitude``, ``dbs_frequency``."""
        o = self.outputs()
        out = {"bg_gpi": o["gpi"], "bg_stn": o["stn"], "bg_beta_power": o["beta_power"], "bg_dopamine": o["dopamine"]}
        if self.inputs == "dbs":
            out["dbs_amplitude"] = o["dbs_amplitude"]
            out["dbs_frequency"] = o["dbs_frequency"]
        return out
