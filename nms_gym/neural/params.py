"""Parameters of one joint's MLMP-CPG and of its descending (MLR) command.

Two frozen, validated dataclasses:

* :class:`CPGParams`: the cell and layer constants of one CPG (a flexor/extensor pair of Rowat–Selverston
  rhythm-generator half-centres with their pattern-formation, motoneuron and sensory neurons);
* :class:`MLRCommand`: the time-varying command from the upper controller (injected current, σs, α_MLR, θ_MLR).

Both load their defaults from the package file ``nms_gym/neural/cpg.toml`` (tables ``[cpg]`` and ``[mlr]``), where every
value has its unit and source; the dataclass defaults are equal to that file (checked by a test).

Both have a ``pack()`` method that returns a flat ``float64`` vector for the numba kernels of :mod:`nms_gym.neural.cpg`.
The layouts are given by the module-level integer constants ``P_*`` (:class:`CPGParams`) and ``C_*``
(:class:`MLRCommand`).

Units: time in s, angles in rad. V, q and the currents are in the model's dimensionless units (A_f = 5 by default).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

import numpy as np

from nms_gym._config import ConfigError, TomlParams

__all__ = [
    "C_ALPHA_MLR",
    "C_HEADER",
    "C_I0",
    "C_I_AMPLITUDE",
    "C_I_FREQUENCY",
    "C_I_PHASE",
    "C_N_ALPHA_STEPS",
    "C_N_I0_STEPS",
    "C_N_SIGMA_STEPS",
    "C_N_THETA_STEPS",
    "C_SIGMA_S",
    "C_THETA_MLR",
    "DEFAULT_TOML",
    "N_PARAMS",
    "P_A_F",
    "P_E_S",
    "P_KICK_AMPLITUDE",
    "P_KICK_ONSET",
    "P_KICK_WIDTH",
    "P_MN_ALPHA",
    "P_MN_THETA",
    "P_PF_ALPHA",
    "P_PF_THETA",
    "P_Q0_E",
    "P_Q0_F",
    "P_RECIP_SLOPE_K",
    "P_RECIP_WEIGHT",
    "P_SIGMA_F",
    "P_SIGMA_S",
    "P_SN_ALPHA_E",
    "P_SN_ALPHA_F",
    "P_SN_THETA_E",
    "P_SN_THETA_F",
    "P_TAU_M",
    "P_TAU_S_OVER_TAU_M",
    "P_THETA_MLR_GAIN",
    "P_V0_E",
    "P_V0_F",
    "P_W_PF_MN",
    "P_W_RG_PF",
    "P_W_SN_MN",
    "CPGParams",
    "MLRCommand",
]

DEFAULT_TOML = Path(__file__).with_name("cpg.toml")
"""The package data file holding every default value (tables ``[cpg]`` and ``[mlr]``)."""

# ----------------------------------------------------------------------------------------------------------------------
# Packed CPGParams layout (index into CPGParams.pack()). The order equals the field order of CPGParams.
P_TAU_M = 0
P_TAU_S_OVER_TAU_M = 1
P_A_F = 2
P_E_S = 3
P_SIGMA_F = 4
P_SIGMA_S = 5
P_V0_F = 6
P_Q0_F = 7
P_V0_E = 8
P_Q0_E = 9
P_KICK_AMPLITUDE = 10
P_KICK_WIDTH = 11
P_KICK_ONSET = 12
P_RECIP_WEIGHT = 13
P_RECIP_SLOPE_K = 14
P_PF_ALPHA = 15
P_PF_THETA = 16
P_W_RG_PF = 17
P_MN_ALPHA = 18
P_MN_THETA = 19
P_W_PF_MN = 20
P_W_SN_MN = 21
P_SN_ALPHA_F = 22
P_SN_THETA_F = 23
P_SN_ALPHA_E = 24
P_SN_THETA_E = 25
P_THETA_MLR_GAIN = 26
N_PARAMS = 27

# ----------------------------------------------------------------------------------------------------------------------
# Packed MLRCommand layout (index into MLRCommand.pack()): a header of C_HEADER values, then the step tables one after
# the other, in the order i0, sigma_s, alpha_MLR, theta_MLR, each as interleaved (time, value) pairs.
C_I0 = 0
C_I_AMPLITUDE = 1
C_I_FREQUENCY = 2
C_I_PHASE = 3
C_SIGMA_S = 4
C_ALPHA_MLR = 5
C_THETA_MLR = 6
C_N_I0_STEPS = 7
C_N_SIGMA_STEPS = 8
C_N_ALPHA_STEPS = 9
C_N_THETA_STEPS = 10
C_HEADER = 11


def _check_number(owner: str, name: str, value: Any) -> float:
    """Return ``value`` as a finite float or raise :class:`ConfigError` naming ``owner.name``."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigError(f"{owner}.{name}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{owner}.{name}: must be finite, got {value!r}")
    return value


@dataclass(frozen=True)
class CPGParams(TomlParams):
    """Constants of one joint's CPG: two Rowat–Selverston half-centres (F = flexor, E = extensor) and their layers.

    Equations (σ(x) = 1/(1 + e^(−x)); X stands for F or E; i_X is the total current injected into X)::

        RG:  τm dV_X/dt = −(V_X − A_f tanh(σf V_X / A_f) + q_X − i_X + w σ(V_other / k))     (w = recip_weight)
             τs dq_X/dt = −q_X + σs (V_X − E_s),   τs = K τm                                    (K = tau_s_over_tau_m)
        PF:  PF_X = σ(pf_alpha α_MLR (w_rg_pf V_X − (pf_theta + theta_mlr_gain θ_MLR)))        (no sensory input, n = 0)
        MN:  MN_X = clip(σ(mn_alpha ((w_pf_mn PF_X + w_sn_mn SN_X)/2 − mn_theta)), 0, 1)       (n = 1, divisor 2)
        SN:  SN_X = σ(sn_alpha_X (φ − sn_theta_X))                                              (φ = joint angle, rad)

    The MN clip is redundant for a sigmoid, but it is kept explicit (and documented) because the MN output is used
    directly as a muscle excitation, which must lie in [0, 1] ([seed]: "output from MN is limited to [0; 1]").

    Every field has a default equal to ``nms_gym/neural/cpg.toml`` (``[cpg]``), so ``CPGParams(sigma_s=6.0)`` overrides
    one value and keeps the author's others. V, q and currents are in the model's dimensionless units.

    Attributes:
        tau_m: membrane time constant τm (s), > 0.
        tau_s_over_tau_m: K = τs/τm (1), > 0; the slow time constant is τs = K·τm.
        A_f: fast-current amplitude A_f (V units), > 0.
        E_s: slow-current reversal potential E_s (V units).
        sigma_f: fast-current shape parameter σf (1), ≥ 0.
        sigma_s: slow-current conductance σs (1), > 0; the frequency knob. Overridden by an :class:`MLRCommand`.
        V0_F: initial membrane potential of the F half-centre (V units).
        q0_F: initial slow current of the F half-centre (V units).
        V0_E: initial membrane potential of the E half-centre (V units).
        q0_E: initial slow current of the E half-centre (V units).
        kick_amplitude: start-pulse current (current units): +amplitude to F, −amplitude to E.
        kick_width: start-pulse duration (s), ≥ 0; the pulse is on for t in [kick_onset, kick_onset + kick_width).
        kick_onset: start-pulse onset (s).
        recip_weight: reciprocal-inhibition weight w (current units), ≥ 0; 0 = uncoupled (the author's model).
        recip_slope_k: slope scale k of the inhibitory sigmoid σ(V_other/k) (V units), > 0.
        pf_alpha: PF sigmoid slope α (1/V units), ≥ 0.
        pf_theta: PF threshold θ (V units).
        theta_mlr_gain: how the commanded θ_MLR moves the PF threshold (1): +1 on both sides is the author's code (one
            θ_MLR added to both thresholds, a co-activation/duty-cycle knob); −1 on the flexor and +1 on the extensor
            side (per-side values in a network file) make θ_MLR the flexion/extension balance of the seed paper
            (θ_MLR > 0: flexion dominates).
        w_rg_pf: RG → PF weight (1).
        mn_alpha: MN sigmoid slope α_MN (1), ≥ 0.
        mn_theta: MN threshold θ_MN (1).
        w_pf_mn: PF → MN weight (1).
        w_sn_mn: SN → MN weight (1); negative = inhibitory joint-limit reflex.
        sn_alpha_F: slope of SN_F (rad⁻¹); > 0 so that SN_F rises towards the flexion limit.
        sn_theta_F: flexion limit, centre of SN_F (rad).
        sn_alpha_E: slope of SN_E (rad⁻¹); < 0 so that SN_E rises as φ decreases towards the extension limit.
        sn_theta_E: extension limit, centre of SN_E (rad).
    """

    _toml = ("nms_gym.neural", "cpg.toml")
    _table = "cpg"

    tau_m: float = 0.1
    tau_s_over_tau_m: float = 20.0
    A_f: float = 5.0
    E_s: float = 0.0
    sigma_f: float = 10.0
    sigma_s: float = 10.0
    V0_F: float = 0.0
    q0_F: float = 0.0
    V0_E: float = 0.0
    q0_E: float = 0.0
    kick_amplitude: float = 1.0
    kick_width: float = 0.08
    kick_onset: float = 0.0
    recip_weight: float = 0.0
    recip_slope_k: float = 1.0
    pf_alpha: float = 0.75
    pf_theta: float = 0.0
    w_rg_pf: float = 1.0
    mn_alpha: float = 5.0
    mn_theta: float = 0.5
    w_pf_mn: float = 1.0
    w_sn_mn: float = 0.0
    sn_alpha_F: float = 5.0
    sn_theta_F: float = 0.5
    sn_alpha_E: float = -5.0
    sn_theta_E: float = -0.5
    theta_mlr_gain: float = 1.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _check_number(owner, f.name, getattr(self, f.name)))
        for name in ("tau_m", "tau_s_over_tau_m", "A_f", "sigma_s", "recip_slope_k"):
            if getattr(self, name) <= 0.0:
                raise ConfigError(f"{owner}.{name}: must be > 0, got {getattr(self, name)!r}")
        for name in ("sigma_f", "kick_width", "recip_weight", "pf_alpha", "mn_alpha"):
            if getattr(self, name) < 0.0:
                raise ConfigError(f"{owner}.{name}: must be >= 0, got {getattr(self, name)!r}")

    @property
    def tau_s(self) -> float:
        """Slow time constant τs = K·τm (s)."""
        return self.tau_m * self.tau_s_over_tau_m

    @property
    def y0(self) -> np.ndarray:
        """Initial state in the kernel layout ``[V_F, q_F, V_E, q_E]`` (float64, shape (4,))."""
        return np.array([self.V0_F, self.q0_F, self.V0_E, self.q0_E], dtype=np.float64)

    def pack(self) -> np.ndarray:
        """Return the parameters as a float64 vector of length ``N_PARAMS`` in the ``P_*`` index layout."""
        p = np.empty(N_PARAMS, dtype=np.float64)
        p[P_TAU_M] = self.tau_m
        p[P_TAU_S_OVER_TAU_M] = self.tau_s_over_tau_m
        p[P_A_F] = self.A_f
        p[P_E_S] = self.E_s
        p[P_SIGMA_F] = self.sigma_f
        p[P_SIGMA_S] = self.sigma_s
        p[P_V0_F] = self.V0_F
        p[P_Q0_F] = self.q0_F
        p[P_V0_E] = self.V0_E
        p[P_Q0_E] = self.q0_E
        p[P_KICK_AMPLITUDE] = self.kick_amplitude
        p[P_KICK_WIDTH] = self.kick_width
        p[P_KICK_ONSET] = self.kick_onset
        p[P_RECIP_WEIGHT] = self.recip_weight
        p[P_RECIP_SLOPE_K] = self.recip_slope_k
        p[P_PF_ALPHA] = self.pf_alpha
        p[P_PF_THETA] = self.pf_theta
        p[P_W_RG_PF] = self.w_rg_pf
        p[P_MN_ALPHA] = self.mn_alpha
        p[P_MN_THETA] = self.mn_theta
        p[P_W_PF_MN] = self.w_pf_mn
        p[P_W_SN_MN] = self.w_sn_mn
        p[P_SN_ALPHA_F] = self.sn_alpha_F
        p[P_SN_THETA_F] = self.sn_theta_F
        p[P_SN_ALPHA_E] = self.sn_alpha_E
        p[P_SN_THETA_E] = self.sn_theta_E
        p[P_THETA_MLR_GAIN] = self.theta_mlr_gain
        return p


_StepTable = tuple[tuple[float, float], ...]


def _check_steps(owner: str, name: str, steps: Any) -> _StepTable:
    """Validate a step table: a sequence of (time s, value) pairs with finite, strictly increasing times."""
    if not isinstance(steps, list | tuple):
        raise ConfigError(f"{owner}.{name}: expected a sequence of (time, value) pairs, got {steps!r}")
    out = []
    for j, pair in enumerate(steps):
        if not isinstance(pair, list | tuple | np.ndarray) or len(pair) != 2:
            raise ConfigError(f"{owner}.{name}[{j}]: expected a (time, value) pair, got {pair!r}")
        t = _check_number(owner, f"{name}[{j}][0]", pair[0])
        v = _check_number(owner, f"{name}[{j}][1]", pair[1])
        if out and t <= out[-1][0]:
            raise ConfigError(f"{owner}.{name}[{j}]: step times must increase strictly, got {t!r} after {out[-1][0]!r}")
        out.append((t, v))
    return tuple(out)


def _step_value(base: float, steps: _StepTable, t: float) -> float:
    value = base
    for ts, v in steps:
        if t >= ts:
            value = v
        else:
            break
    return value


@dataclass(frozen=True)
class MLRCommand(TomlParams):
    """The descending command from the upper controller (MLR / basal ganglia) to one CPG.

    ``i_inj(t) = i0(t) + i_amplitude · sin(2π · i_frequency · t + i_phase)`` goes +i_inj to the flexor and −i_inj to the
    extensor half-centre (mirror drive, the author's convention). σs, α_MLR and θ_MLR are piecewise constant: a base
    value, changed to each step's value from the step's time on (a step at time ``ts`` holds for ``t >= ts``). The
    i0 base is also piecewise constant through ``i0_steps``. When a command is given to the simulator, its σs replaces
    ``CPGParams.sigma_s`` (use :meth:`for_params` to start from the cell's σs).

    Defaults equal the ``[mlr]`` table of ``nms_gym/neural/cpg.toml``.

    Attributes:
        i0: tonic injected current (current units).
        i_amplitude: amplitude of the sinusoidal part of i_inj (current units).
        i_frequency: frequency of the sinusoidal part (Hz), ≥ 0.
        i_phase: phase of the sinusoidal part at t = 0 (rad).
        sigma_s: slow conductance σs before any step (1), > 0.
        alpha_MLR: PF gain α_MLR before any step (1), ≥ 0; 0 makes PF = 0.5 (rhythm deletion, RG unaffected).
        theta_MLR: PF threshold shift θ_MLR before any step (V units).
        i0_steps: ((time s, i0), ...) steps of i0.
        sigma_s_steps: ((time s, σs), ...) steps of σs; every value > 0.
        alpha_MLR_steps: ((time s, α_MLR), ...) steps of α_MLR; every value ≥ 0.
        theta_MLR_steps: ((time s, θ_MLR), ...) steps of θ_MLR.
    """

    _toml = ("nms_gym.neural", "cpg.toml")
    _table = "mlr"

    i0: float = 0.0
    i_amplitude: float = 0.0
    i_frequency: float = 0.0
    i_phase: float = 0.0
    sigma_s: float = 10.0
    alpha_MLR: float = 1.0
    theta_MLR: float = 0.0
    i0_steps: tuple[tuple[float, float], ...] = ()
    sigma_s_steps: tuple[tuple[float, float], ...] = ()
    alpha_MLR_steps: tuple[tuple[float, float], ...] = ()
    theta_MLR_steps: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name in ("i0", "i_amplitude", "i_frequency", "i_phase", "sigma_s", "alpha_MLR", "theta_MLR"):
            object.__setattr__(self, name, _check_number(owner, name, getattr(self, name)))
        for name in ("i0_steps", "sigma_s_steps", "alpha_MLR_steps", "theta_MLR_steps"):
            object.__setattr__(self, name, _check_steps(owner, name, getattr(self, name)))
        if self.i_frequency < 0.0:
            raise ConfigError(f"{owner}.i_frequency: must be >= 0, got {self.i_frequency!r}")
        if self.sigma_s <= 0.0:
            raise ConfigError(f"{owner}.sigma_s: must be > 0, got {self.sigma_s!r}")
        for j, (_, v) in enumerate(self.sigma_s_steps):
            if v <= 0.0:
                raise ConfigError(f"{owner}.sigma_s_steps[{j}]: sigma_s must be > 0, got {v!r}")
        if self.alpha_MLR < 0.0:
            raise ConfigError(f"{owner}.alpha_MLR: must be >= 0, got {self.alpha_MLR!r}")
        for j, (_, v) in enumerate(self.alpha_MLR_steps):
            if v < 0.0:
                raise ConfigError(f"{owner}.alpha_MLR_steps[{j}]: alpha_MLR must be >= 0, got {v!r}")

    def at(self, t: float) -> tuple[float, float, float, float]:
        """Return ``(i_inj, sigma_s, alpha_MLR, theta_MLR)`` at time ``t`` (s).

        ``i_inj`` is the flexor's share; the extensor receives ``-i_inj``. The start pulse (kick) is not included:
        it belongs to :class:`CPGParams` and is added by ``injected_currents``.
        """
        i0 = _step_value(self.i0, self.i0_steps, t)
        i_inj = i0 + self.i_amplitude * math.sin(2.0 * math.pi * self.i_frequency * t + self.i_phase)
        return (
            i_inj,
            _step_value(self.sigma_s, self.sigma_s_steps, t),
            _step_value(self.alpha_MLR, self.alpha_MLR_steps, t),
            _step_value(self.theta_MLR, self.theta_MLR_steps, t),
        )

    def pack(self) -> np.ndarray:
        """Return the command as a float64 vector in the ``C_*`` layout, for the numba kernel ``mlr_at``.

        Layout: ``[i0, i_amplitude, i_frequency, i_phase, sigma_s, alpha_MLR, theta_MLR, n_i0, n_sigma, n_alpha,
        n_theta]`` followed by the i0, σs, α_MLR and θ_MLR step tables, each as ``t_0, v_0, t_1, v_1, ...``.
        """
        tables = (self.i0_steps, self.sigma_s_steps, self.alpha_MLR_steps, self.theta_MLR_steps)
        header = [
            self.i0,
            self.i_amplitude,
            self.i_frequency,
            self.i_phase,
            self.sigma_s,
            self.alpha_MLR,
            self.theta_MLR,
            *(float(len(s)) for s in tables),
        ]
        body = [x for steps in tables for pair in steps for x in pair]
        return np.array(header + body, dtype=np.float64)

    @classmethod
    def for_params(cls, params: CPGParams, **changes: Any) -> Self:
        """A command whose base σs is the cell's ``params.sigma_s``, with other fields set by ``changes``."""
        changes.setdefault("sigma_s", params.sigma_s)
        return cls(**changes)

