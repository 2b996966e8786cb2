"""Parameters of the basal-ganglia circuit, its deep-brain stimulation and its GPi → MLR map.

Three frozen, validated dataclasses:

* :class:`BGParams`: every constant of the firing-rate circuit and its ``dopamine`` level;
* :class:`DBS`: a pulse train delivered to the STN;
* :class:`MLRMapParams`: the constants of :func:`nms_gym.bg.mlr_command_from_gpi`.

:class:`BGParams` and :class:`MLRMapParams` load their defaults from the package file ``nms_gym/bg/bg.toml`` (tables
``[bg]`` and ``[mlr_map]``), where every value has its unit and source tag; the dataclass defaults equal that file
(checked by a test). Units: s, spikes/s (every rate and every population input is in spikes/s).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from nms_gym._config import ConfigError, TomlParams
from nms_gym.bg import _kernel as K

__all__ = ["DBS", "DEFAULT_TOML", "NUCLEI", "BGParams", "MLRMapParams"]

DEFAULT_TOML = Path(__file__).with_name("bg.toml")
"""The package data file holding every default value (tables ``[bg]`` and ``[mlr_map]``)."""

NUCLEI = K.NUCLEI
"""Population names in the kernel's order: ``("D1", "D2", "STN", "GPe", "GPi", "Thal")``."""

# delay field names in the kernel's D_* order
MAX_RATE = 1000.0
"""spikes/s, the highest firing rate an input may ask for: a neuron's absolute refractory period is about 1 ms."""
MAX_DELAY_S = 0.02
"""s, the longest transmission delay accepted: the circuit's axonal + synaptic delays are 1-12 ms [HTB 2010 Table 1;
Pavlides et al. 2015]; beyond this the STN-GPe loop's resonance moves out of the beta band it models [design]."""
_DELAY_FIELDS = ("T_SG", "T_GS", "T_GG", "T_D2G", "T_D1GPi", "T_SGPi", "T_GGPi", "T_GPiThal")


def _number(owner: str, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigError(f"{owner}.{name}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{owner}.{name}: must be finite, got {value!r}")
    return value


def _lerp(healthy: float, depleted: float, dopamine: float) -> float:
    """A dopamine-dependent value: ``depleted + (healthy - depleted) * dopamine``."""
    return depleted + (healthy - depleted) * dopamine


def _rate_to_input(rate: float, m: float, b: float) -> float:
    """Inverse of the HTB sigmoid ``r = M / (1 + ((M - B)/B) exp(-4u/M))``: the input u giving ``rate``."""
    return (math.log(rate / (m - rate)) + math.log((m - b) / b)) * m / 4.0


def _sigmoid(u: float, m: float, b: float) -> float:
    return m / (1.0 + (m - b) / b * math.exp(-4.0 * u / m))


@dataclass(frozen=True)
class BGParams(TomlParams):
    """Constants of the basal-ganglia–thalamic rate circuit (striatum D1/D2, STN, GPe, GPi/SNr, thalamus).

    Per action channel i, every population X has an activation u_X (in spikes/s of weighted input) and a rate
    r_X (spikes/s)::

        τ_X du_X/dt = −u_X + I_X(t),      r_X = M_X / (1 + ((M_X − B_X)/B_X) e^(−4 u_X / M_X))

        I_D1   = w_CStr (1 + λ) C_i + I0_Str      I_D2 = w_CStr (1 − λ) C_i + I0_Str + d2_drive + w_move_D2 m_i
        I_STN  = w_CS C_i − w_GS GPe_i(t − T_GS) + I0_STN
        I_GPe  = w_SG S̃(t − T_SG) − w_GG GPe_i(t − T_GG) − w_D2G D2_i(t − T_D2G) + I0_GPe
        I_GPi  = w_SGPi S̃(t − T_SGPi) − w_GGPi GPe_i(t − T_GGPi) − w_D1GPi D1_i(t − T_D1GPi) + I0_GPi
        I_Thal = w_CThal C_i − w_GPiThal GPi_i(t − T_GPiThal) + I0_Thal
        S̃      = (1 − stn_diffuse) STN_i + stn_diffuse · mean_j STN_j

    m_i is channel i's movement input (0 at rest, 1 moving; :meth:`BGCircuit.set_movement`).
    C_i is channel i's cortical rate (tonic ``cortex_rate`` by default, plus an Ornstein–Uhlenbeck fluctuation of sd
    ``noise_sd`` and correlation time ``noise_tau``). The sigmoid is that of Nevado-Holgado, Terry & Bogacz (2010);
    the D1/D2 gains (1 ± λ) are those of Gurney, Prescott & Redgrave (2001). The dopamine level d ∈ [0, 1] sets
    λ, w_CS, w_GS, w_SG, w_GG and the extra D2 drive (0 when healthy) by linear interpolation between their
    ``*_healthy`` (d = 1) and ``*_depleted`` (d = 0) values. The tonic drives I0_X are not parameters:
    :meth:`tonic_drives` derives them so that the healthy equilibrium (d = 1, default cortex) has the
    ``rate_*_healthy`` rates (the D2 rate then follows from the shared
    striatal drive). This activation ("voltage") form has the same equilibria and the same linearisation as HTB's
    rate form, hence HTB's oscillation conditions; it lets a stimulation current be integrated by the membrane.

    Every field has a default equal to ``nms_gym/bg/bg.toml`` (``[bg]``): ``BGParams(dopamine=0.3)`` changes one value.
    See the TOML file for each value's unit and source; the stimulation model (pulse-driven block) is that of
    :class:`DBS`.
    """

    _toml = ("nms_gym.bg", "bg.toml")
    _table = "bg"

    dopamine: float = 1.0
    n_channels: int = 2
    cortex_rate: float = 20.0
    noise_sd: float = 1.0
    noise_tau: float = 0.01
    tau_D1: float = 0.01
    tau_D2: float = 0.01
    tau_STN: float = 0.0128
    tau_GPe: float = 0.02
    tau_GPi: float = 0.02
    tau_Thal: float = 0.01
    M_D1: float = 65.0
    B_D1: float = 0.1
    M_D2: float = 65.0
    B_D2: float = 0.1
    M_STN: float = 300.0
    B_STN: float = 10.0
    M_GPe: float = 400.0
    B_GPe: float = 20.0
    M_GPi: float = 400.0
    B_GPi: float = 20.0
    M_Thal: float = 200.0
    B_Thal: float = 5.0
    T_SG: float = 0.006
    T_GS: float = 0.006
    T_GG: float = 0.004
    T_D2G: float = 0.005
    T_D1GPi: float = 0.005
    T_SGPi: float = 0.006
    T_GGPi: float = 0.003
    T_GPiThal: float = 0.005
    rate_D1_healthy: float = 6.0
    rate_STN_healthy: float = 20.0
    rate_GPe_healthy: float = 70.0
    rate_GPi_healthy: float = 70.0
    rate_Thal_healthy: float = 20.0
    w_CStr: float = 2.25
    lambda_healthy: float = 0.2
    lambda_depleted: float = 0.0
    w_CS_healthy: float = 10.0
    w_CS_depleted: float = 13.5
    w_GS_healthy: float = 5.0
    w_GS_depleted: float = 7.5
    w_SG_healthy: float = 3.0
    w_SG_depleted: float = 4.0
    w_GG_healthy: float = 1.0
    w_GG_depleted: float = 0.6
    w_D2G: float = 25.0
    d2_drive_depleted: float = 10.5
    w_D1GPi: float = 6.0
    w_SGPi: float = 3.0
    w_GGPi: float = 0.15
    w_CThal: float = 3.0
    w_GPiThal: float = 0.5
    stn_diffuse: float = 1.0
    dbs_release: float = 0.5
    dbs_recovery_tau: float = 0.06
    dbs_block_tau: float = 0.2
    dbs_block_half: float = 20.0
    dbs_block_hill: float = 10.0
    w_move_D2: float = -2.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for f in dataclasses.fields(self):
            if f.name == "n_channels":
                continue
            object.__setattr__(self, f.name, _number(owner, f.name, getattr(self, f.name)))
        n = self.n_channels
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ConfigError(f"{owner}.n_channels: expected an integer >= 1, got {n!r}")
        object.__setattr__(self, "n_channels", int(n))
        if not 0.0 <= self.dopamine <= 1.0:
            raise ConfigError(f"{owner}.dopamine: must lie in [0, 1] (1 = healthy), got {self.dopamine!r}")
        positive = ("noise_tau", "dbs_recovery_tau", "dbs_block_tau", "dbs_block_half", "dbs_block_hill",
                    *(f"tau_{x}" for x in NUCLEI), *_DELAY_FIELDS)  # fmt: skip
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise ConfigError(f"{owner}.{name}: must be > 0, got {getattr(self, name)!r}")
        for x in NUCLEI:
            m, b = getattr(self, f"M_{x}"), getattr(self, f"B_{x}")
            if not 0.0 < b < m:
                raise ConfigError(f"{owner}.B_{x}: must satisfy 0 < B_{x} < M_{x} = {m!r}, got {b!r}")
        for x in ("D1", "STN", "GPe", "GPi", "Thal"):
            r, m = getattr(self, f"rate_{x}_healthy"), getattr(self, f"M_{x}")
            if not 0.0 < r < m:
                raise ConfigError(f"{owner}.rate_{x}_healthy: must satisfy 0 < rate < M_{x} = {m!r}, got {r!r}")
        nonneg = (
            "cortex_rate",
            "noise_sd",
            "w_CStr",
            "w_CS_healthy",
            "w_CS_depleted",
            "w_GS_healthy",
            "w_GS_depleted",
            "w_SG_healthy",
            "w_SG_depleted",
            "w_GG_healthy",
            "w_GG_depleted",
            "w_D2G",
            "d2_drive_depleted",
            "w_D1GPi",
            "w_SGPi",
            "w_GGPi",
            "w_CThal",
            "w_GPiThal",
        )
        for name in nonneg:
            value = getattr(self, name)
            if value < 0.0:
                raise ConfigError(f"{owner}.{name}: must be >= 0 (the sign is in the equations), got {value!r}")
        for name in ("lambda_healthy", "lambda_depleted"):
            if not -1.0 < getattr(self, name) < 1.0:
                raise ConfigError(f"{owner}.{name}: must lie in (-1, 1), got {getattr(self, name)!r}")
        if self.cortex_rate > MAX_RATE:
            raise ConfigError(f"{owner}.cortex_rate: must be at most {MAX_RATE:g} spikes/s (a neuron's refractory "
                              f"period), got {self.cortex_rate!r}")  # fmt: skip
        for name in _DELAY_FIELDS:
            if getattr(self, name) > MAX_DELAY_S:
                raise ConfigError(f"{owner}.{name}: a transmission delay of the circuit is a few ms (at most "
                                  f"{MAX_DELAY_S * 1e3:g} ms here: longer ones make another oscillator), got "
                                  f"{getattr(self, name)!r} s")  # fmt: skip
        if not 0.0 <= self.stn_diffuse <= 1.0:
            raise ConfigError(f"{owner}.stn_diffuse: must lie in [0, 1], got {self.stn_diffuse!r}")
        if not 0.0 < self.dbs_release <= 1.0:
            raise ConfigError(f"{owner}.dbs_release: must lie in (0, 1], got {self.dbs_release!r}")

    # ------------------------------------------------------------------------------------------------------------------
    def effective(self, dopamine: float | None = None) -> dict[str, float]:
        """The dopamine-dependent values at ``dopamine`` (default: this object's): λ, w_CS, w_GS, w_SG, w_GG."""
        d = self.dopamine if dopamine is None else float(dopamine)
        return {
            "lambda": _lerp(self.lambda_healthy, self.lambda_depleted, d),
            "w_CS": _lerp(self.w_CS_healthy, self.w_CS_depleted, d),
            "w_GS": _lerp(self.w_GS_healthy, self.w_GS_depleted, d),
            "w_SG": _lerp(self.w_SG_healthy, self.w_SG_depleted, d),
            "w_GG": _lerp(self.w_GG_healthy, self.w_GG_depleted, d),
            "d2_drive": _lerp(0.0, self.d2_drive_depleted, d),
        }

    def tonic_drives(self) -> dict[str, float]:
        """The tonic inputs I0_X (spikes/s) [derived]: they put the healthy equilibrium at the ``rate_*_healthy`` rates.

        At dopamine 1 and the default cortex (all channels at ``cortex_rate``, so S̃ = STN) every equation is solved
        for its I0 with the target rates inserted. D1 and D2 share the striatal drive (fixed by ``rate_D1_healthy``).
        """
        h = self.effective(1.0)
        c = self.cortex_rate
        d1 = self.rate_D1_healthy
        i0_str = _rate_to_input(d1, self.M_D1, self.B_D1) - self.w_CStr * (1.0 + h["lambda"]) * c
        d2 = _sigmoid(self.w_CStr * (1.0 - h["lambda"]) * c + i0_str, self.M_D2, self.B_D2)
        s, g, gi = self.rate_STN_healthy, self.rate_GPe_healthy, self.rate_GPi_healthy
        return {
            "D1": i0_str,
            "D2": i0_str,
            "STN": _rate_to_input(s, self.M_STN, self.B_STN) - h["w_CS"] * c + h["w_GS"] * g,
            "GPe": _rate_to_input(g, self.M_GPe, self.B_GPe) - h["w_SG"] * s + h["w_GG"] * g + self.w_D2G * d2,
            "GPi": _rate_to_input(gi, self.M_GPi, self.B_GPi) - self.w_SGPi * s + self.w_GGPi * g + self.w_D1GPi * d1,
            "Thal": _rate_to_input(self.rate_Thal_healthy, self.M_Thal, self.B_Thal)
            - self.w_CThal * c
            + self.w_GPiThal * gi,
        }

    def delay_steps(self, dt: float) -> np.ndarray:
        """The delays in integration steps (int64, kernel ``D_*`` order); each must be a whole number ≥ 1 of ``dt``."""
        out = np.empty(K.N_DELAYS, dtype=np.int64)
        for j, name in enumerate(_DELAY_FIELDS):
            value = getattr(self, name)
            steps = value / dt
            k = round(steps)
            if k < 1 or abs(steps - k) > 1e-6 * max(1.0, steps):
                raise ValueError(
                    f"dt: {dt!r} s does not divide BGParams.{name} = {value!r} s into a whole number (>= 1) of steps"
                )
            out[j] = k
        return out

    def pack(self, dt: float, dopamine: float | None = None) -> np.ndarray:
        """The kernel's parameter column (float64, shape (N_P,)) for step ``dt`` and ``dopamine`` (default: own)."""
        eff = self.effective(dopamine)
        drives = self.tonic_drives()
        p = np.zeros(K.N_P, dtype=np.float64)
        for i, x in enumerate(NUCLEI):
            m, b = getattr(self, f"M_{x}"), getattr(self, f"B_{x}")
            p[K.P_DECAY + i] = math.exp(-dt / getattr(self, f"tau_{x}"))
            p[K.P_M + i] = m
            p[K.P_A + i] = 4.0 / m
            p[K.P_B + i] = math.log((m - b) / b)
            p[K.P_BIAS + i] = drives[x]
        p[K.P_BIAS + K.N_D2] += eff["d2_drive"]
        p[K.P_W_CD1] = self.w_CStr * (1.0 + eff["lambda"])
        p[K.P_W_CD2] = self.w_CStr * (1.0 - eff["lambda"])
        p[K.P_W_CS] = eff["w_CS"]
        p[K.P_W_GS] = eff["w_GS"]
        p[K.P_W_SG] = eff["w_SG"]
        p[K.P_W_GG] = eff["w_GG"]
        p[K.P_W_D2G] = self.w_D2G
        p[K.P_W_D1GI] = self.w_D1GPi
        p[K.P_W_SGI] = self.w_SGPi
        p[K.P_W_GGI] = self.w_GGPi
        p[K.P_W_CT] = self.w_CThal
        p[K.P_W_GIT] = self.w_GPiThal
        p[K.P_DIFFUSE] = self.stn_diffuse
        a = math.exp(-dt / self.noise_tau)
        p[K.P_ETA_DECAY] = a
        p[K.P_ETA_KICK] = self.noise_sd * math.sqrt(1.0 - a * a)
        p[K.P_SYN_U] = self.dbs_release
        p[K.P_SYN_DECAY] = math.exp(-dt / self.dbs_recovery_tau)
        p[K.P_BLK_DECAY] = math.exp(-dt / self.dbs_block_tau)
        p[K.P_BLK_HALF] = self.dbs_block_half
        p[K.P_BLK_HILL] = self.dbs_block_hill
        p[K.P_W_MOVE_D2] = self.w_move_D2
        return p


@dataclass(frozen=True)
class DBS:
    """A train of deep-brain-stimulation pulses delivered to the STN.

    The first pulse starts at ``onset_s``, each next one ``1 / frequency_hz`` after the last, while
    ``onset_s <= t < offset_s`` (a frequency changed during the train takes effect from the last pulse).

    How pulses enter the rate model (pulses, not the train's being on, do the work): each pulse adds its charge
    (``pulse_width_s`` / 60 µs) to a block drive z that decays with ``BGParams.dbs_block_tau``; the activated
    fraction ``amplitude`` of the STN output is stimulus-locked in proportion ``b = h / (1 + h)``,
    ``h = (z / dbs_block_half)^dbs_block_hill``, and its own (intrinsic) output is replaced by pulse-evoked volleys
    that reach GPe and GPi at the STN's efferent delays through depressing synapses (each volley uses the fraction
    ``BGParams.dbs_release`` of the available resource, which recovers with ``BGParams.dbs_recovery_tau``)::

        STN_out = (1 − amplitude · b) · STN_soma + amplitude · b · Σ_k x(t_k) δ(t − t_k)

    with x the available resource (1 at rest). z averages ``charge · frequency · dbs_block_tau``, so with the
    defaults 60-µs pulses reach half block at 100 Hz: below about 50 Hz a pulse-evoked spike replaces (resets) an
    intrinsic one and the output keeps its rate and pattern, whatever the amplitude (no free lesion at 0–1 Hz);
    at 130–185 Hz the activated cells' output is the pulse-locked train. This is the "functional ablation" /
    informational-lesion reading of STN high-frequency stimulation: Moran et al. 2011 (MPTP primates: pallidal mean
    rates unchanged, responses shaped by short-term synaptic depression, the STN's information transmission cut),
    Grill, Snyder & Miocinovic 2004 (NeuroReport 15:1137) and Garcia et al. 2003 (J Neurosci 23:8743: silencing or
    time-locked firing during HFS) [unverified]. Earlier models injected the pulse as a current into STN cells (Rubin &
    Terman 2004, J Comput Neurosci 16:211); in a population rate model, whose sigmoid caps the rate at M_STN, a
    60–90 µs current pulse changes the STN rate by only a few spikes/s, hence the volley form. The pulse width is
    shorter than every time constant of the model: it enters through the charge only.

    Attributes:
        amplitude: fraction of the STN output activated by each pulse, in [0, 1] (the model's stimulus strength;
            the relation to mA and electrode geometry lies outside a rate model).
        frequency_hz: pulse rate (Hz), > 0; clinical STN DBS uses about 130 Hz.
        pulse_width_s: pulse width (s), 0 < width < 1 / frequency_hz; clinical 60–90 µs.
        target: the stimulated nucleus; only ``"STN"``.
        onset_s: time of the first pulse (s), ≥ 0.
        offset_s: end of the train (s), > onset_s; ``None`` = never.
    """

    amplitude: float
    frequency_hz: float = 130.0
    pulse_width_s: float = 60e-6
    target: Literal["STN"] = "STN"
    onset_s: float = 0.0
    offset_s: float | None = None

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name in ("amplitude", "frequency_hz", "pulse_width_s", "onset_s"):
            object.__setattr__(self, name, _number(owner, name, getattr(self, name)))
        if self.offset_s is not None:
            object.__setattr__(self, "offset_s", _number(owner, "offset_s", self.offset_s))
            if self.offset_s <= self.onset_s:
                raise ConfigError(f"{owner}.offset_s: must be > onset_s = {self.onset_s!r}, got {self.offset_s!r}")
        if self.target != "STN":
            raise ConfigError(f"{owner}.target: only 'STN' is modelled, got {self.target!r}")
        if not 0.0 <= self.amplitude <= 1.0:
            raise ConfigError(f"{owner}.amplitude: the activated fraction must lie in [0, 1], got {self.amplitude!r}")
        if self.frequency_hz <= 0.0:
            raise ConfigError(f"{owner}.frequency_hz: must be > 0, got {self.frequency_hz!r}")
        if not 0.0 < self.pulse_width_s < 1.0 / self.frequency_hz:
            raise ConfigError(
                f"{owner}.pulse_width_s: must satisfy 0 < width < 1/frequency_hz = {1.0 / self.frequency_hz!r} s, "
                f"got {self.pulse_width_s!r}"
            )
        if self.onset_s < 0.0:
            raise ConfigError(f"{owner}.onset_s: must be >= 0, got {self.onset_s!r}")

    @property
    def charge(self) -> float:
        """Charge per pulse relative to a 60-µs pulse of the same amplitude (the unit of the block drive)."""
        return self.pulse_width_s / 60e-6

    @property
    def end_s(self) -> float:
        """End of the train (s); ``inf`` when ``offset_s`` is None."""
        return math.inf if self.offset_s is None else self.offset_s


@dataclass(frozen=True)
class MLRMapParams(TomlParams):
    """Constants of the GPi → MLR map (:func:`nms_gym.bg.mlr_command_from_gpi`); defaults equal ``[mlr_map]``.

    ``command = clip(neutral + gain · g, ranges)``, ``g = (GPi + pattern_gain · A_β − gpi_ref) / gpi_scale``, for the
    four values ``[i_inj, sigma_s, alpha_MLR, theta_MLR]``; ``A_β = √(2 P_β)`` is the amplitude of the GPi's beta
    pattern (``P_β`` its online beta power).
    """

    _toml = ("nms_gym.bg", "bg.toml")
    _table = "mlr_map"

    gpi_ref: float = 74.0
    gpi_scale: float = 108.0
    pattern_gain: float = 8.0
    neutral_i_inj: float = 0.0
    neutral_sigma_s: float = 10.0
    neutral_alpha_MLR: float = 1.0
    neutral_theta_MLR: float = 0.0
    gain_i_inj: float = 0.0
    gain_sigma_s: float = -0.5
    gain_alpha_MLR: float = -0.4
    gain_theta_MLR: float = 0.0
    i_inj_min: float = -4.0
    i_inj_max: float = 4.0
    sigma_s_min: float = 6.0
    sigma_s_max: float = 25.0
    alpha_MLR_min: float = 0.0
    alpha_MLR_max: float = 2.0
    theta_MLR_min: float = -4.0
    theta_MLR_max: float = 4.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _number(owner, f.name, getattr(self, f.name)))
        if self.gpi_scale <= 0.0:
            raise ConfigError(f"{owner}.gpi_scale: must be > 0, got {self.gpi_scale!r}")
        if self.pattern_gain < 0.0:
            raise ConfigError(f"{owner}.pattern_gain: must be >= 0 (synchronised inhibition is not excitation), "
                              f"got {self.pattern_gain!r}")  # fmt: skip
        for name in ("i_inj", "sigma_s", "alpha_MLR", "theta_MLR"):
            lo, hi = getattr(self, f"{name}_min"), getattr(self, f"{name}_max")
            if not lo < hi:
                raise ConfigError(f"{owner}.{name}_max: must be > {name}_min = {lo!r}, got {hi!r}")
            neutral = getattr(self, f"neutral_{name}")
            if not lo <= neutral <= hi:
                raise ConfigError(f"{owner}.neutral_{name}: must lie in [{lo!r}, {hi!r}], got {neutral!r}")
        if self.sigma_s_min <= 0.0:
            raise ConfigError(f"{owner}.sigma_s_min: sigma_s must stay > 0, got {self.sigma_s_min!r}")
        if self.alpha_MLR_min < 0.0:
            raise ConfigError(f"{owner}.alpha_MLR_min: alpha_MLR must stay >= 0, got {self.alpha_MLR_min!r}")

    @property
    def neutral(self) -> np.ndarray:
        """``[i_inj, sigma_s, alpha_MLR, theta_MLR]`` at g = 0 (float64, shape (4,))."""
        return np.array([self.neutral_i_inj, self.neutral_sigma_s, self.neutral_alpha_MLR, self.neutral_theta_MLR])

    @property
    def gain(self) -> np.ndarray:
        """Change of the four commands per unit g (float64, shape (4,))."""
        return np.array([self.gain_i_inj, self.gain_sigma_s, self.gain_alpha_MLR, self.gain_theta_MLR])

    @property
    def low(self) -> np.ndarray:
        """Lower ends of the four action ranges (float64, shape (4,))."""
        return np.array([self.i_inj_min, self.sigma_s_min, self.alpha_MLR_min, self.theta_MLR_min])

    @property
    def high(self) -> np.ndarray:
        """Upper ends of the four action ranges (float64, shape (4,))."""
        return np.array([self.i_inj_max, self.sigma_s_max, self.alpha_MLR_max, self.theta_MLR_max])

