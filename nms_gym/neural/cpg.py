"""Numba kernels of one joint's MLMP-CPG and an open-loop simulator built on them.

The kernels are plain ``@numba.njit(cache=True)`` functions of float64 arrays and scalars. They allocate nothing, so
a closed-loop integrator can call them inside its own fixed-step loop, next to the body's kernels:

* :func:`cpg_derivative` — time derivative of the 4-state RG pair (optionally with reciprocal inhibition);
* :func:`cpg_layers` — PF and MN outputs from the RG state (MN clipped to [0, 1]);
* :func:`sensory` — the two joint-limit sensory neurons from a joint angle;
* :func:`injected_currents` — the command current plus the start pulse (kick), mirrored to F and E;
* :func:`mlr_at` — evaluation of a packed :class:`~nms_gym.neural.params.MLRCommand` at a time.

Each array function wraps a scalar core (:func:`rg_rates`, :func:`pf_output`, :func:`mn_output`, :func:`sn_output`,
:func:`kick_currents`, :func:`mlr_values`) that reads its parameters at an offset of a flat array and returns floats;
the compiled closed loop calls the cores directly, since every array view costs an allocation in numba.

State layout per CPG (``N_CPG_STATES = 4``): ``[V_F, q_F, V_E, q_E]`` (indices ``S_V_F, S_Q_F, S_V_E, S_Q_E``).
Layer output layout (``N_LAYER_OUTPUTS = 4``): ``[PF_F, PF_E, MN_F, MN_E]``. Parameter layouts: the ``P_*`` and ``C_*``
constants of :mod:`nms_gym.neural.params`.

:func:`simulate_cpg` integrates one CPG in open loop (sensory input SN = 0) with classic fourth-order Runge–Kutta at a
fixed step, evaluating all currents and commands at the stage times, and records every step in a :class:`CPGTrace`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numba
import numpy as np
from numpy.typing import ArrayLike

from nms_gym._limits import check_recording
from nms_gym._vmath import vlogistic, vtanh
from nms_gym.neural.params import (
    C_ALPHA_MLR,
    C_HEADER,
    C_I0,
    C_I_AMPLITUDE,
    C_I_FREQUENCY,
    C_I_PHASE,
    C_N_ALPHA_STEPS,
    C_N_I0_STEPS,
    C_N_SIGMA_STEPS,
    C_N_THETA_STEPS,
    C_SIGMA_S,
    C_THETA_MLR,
    P_A_F,
    P_E_S,
    P_KICK_AMPLITUDE,
    P_KICK_ONSET,
    P_KICK_WIDTH,
    P_MN_ALPHA,
    P_MN_THETA,
    P_PF_ALPHA,
    P_PF_THETA,
    P_RECIP_SLOPE_K,
    P_RECIP_WEIGHT,
    P_SIGMA_F,
    P_SN_ALPHA_E,
    P_SN_ALPHA_F,
    P_SN_THETA_E,
    P_SN_THETA_F,
    P_TAU_M,
    P_TAU_S_OVER_TAU_M,
    P_THETA_MLR_GAIN,
    P_W_PF_MN,
    P_W_RG_PF,
    P_W_SN_MN,
    CPGParams,
    MLRCommand,
)

__all__ = [
    "MN_DIVISOR",
    "N_CPG_STATES",
    "N_LAYER_OUTPUTS",
    "O_MN_E",
    "O_MN_F",
    "O_PF_E",
    "O_PF_F",
    "PF_DIVISOR",
    "S_Q_E",
    "S_Q_F",
    "S_V_E",
    "S_V_F",
    "CPGTrace",
    "cpg_derivative",
    "cpg_layers",
    "injected_currents",
    "kick_currents",
    "logistic",
    "mlr_at",
    "mlr_constant",
    "mlr_values",
    "mn_output",
    "mn_output_ext",
    "pf_output",
    "rg_rates",
    "sensory",
    "simulate_cpg",
    "sn_output",
]

N_CPG_STATES = 4
S_V_F = 0
S_Q_F = 1
S_V_E = 2
S_Q_E = 3

N_LAYER_OUTPUTS = 4
O_PF_F = 0
O_PF_E = 1
O_MN_F = 2
O_MN_E = 3

PF_DIVISOR = 1.0
"""(n + 1) of the PF input with n = 0 sensory inputs (the author's code has none at PF)."""
MN_DIVISOR = 2.0
"""(n + 1) of the MN input with n = 1 sensory input (the author's "/2")."""


@numba.njit(cache=True, inline="always")
def logistic(x: float) -> float:
    """σ(x) = 1/(1 + e^(−x)) without overflow for large |x| (branch-free: :func:`nms_gym._vmath.vlogistic`)."""
    return vlogistic(x)


@numba.njit(cache=True, inline="always")
def rg_rates(
    v_f: float, q_f: float, v_e: float, q_e: float, i_F: float, i_E: float, sigma_s: float, p: np.ndarray, o: int
) -> tuple[float, float, float, float]:
    """d/dt of the RG pair ``(V_F, q_F, V_E, q_E)`` with the packed parameters at ``p[o:]``: the scalar core of
    :func:`cpg_derivative` (the compiled closed loop calls it without building array views)."""
    tau_m = p[o + P_TAU_M]
    tau_s = tau_m * p[o + P_TAU_S_OVER_TAU_M]
    a_f = p[o + P_A_F]
    g = p[o + P_SIGMA_F] / a_f
    e_s = p[o + P_E_S]
    w = p[o + P_RECIP_WEIGHT]  # reciprocal inhibition (w = 0: none; computed anyway, so that lane loops vectorise)
    k = p[o + P_RECIP_SLOPE_K]
    i_F = i_F - w * logistic(v_e / k)
    i_E = i_E - w * logistic(v_f / k)
    return (
        -(v_f - a_f * vtanh(g * v_f) + q_f - i_F) / tau_m,
        (-q_f + sigma_s * (v_f - e_s)) / tau_s,
        -(v_e - a_f * vtanh(g * v_e) + q_e - i_E) / tau_m,
        (-q_e + sigma_s * (v_e - e_s)) / tau_s,
    )


@numba.njit(cache=True)
def cpg_derivative(y: np.ndarray, i_F: float, i_E: float, sigma_s: float, p: np.ndarray, dy: np.ndarray) -> None:
    """Write d/dt of the RG pair state ``y = [V_F, q_F, V_E, q_E]`` into ``dy`` (both float64, shape (4,)).

    Args:
        y: state of the two Rowat–Selverston half-centres.
        i_F: total current injected into F (command + kick + anything else, computed by the caller).
        i_E: total current injected into E.
        sigma_s: slow conductance σs to use (the commanded one; ``p[P_SIGMA_S]`` is not read).
        p: packed :class:`CPGParams` (``CPGParams.pack()``).
        dy: output, overwritten.

    With ``p[P_RECIP_WEIGHT] = w > 0`` each cell also receives −w·σ(V_other/k) (reciprocal inhibition).
    """
    dy[0], dy[1], dy[2], dy[3] = rg_rates(y[0], y[1], y[2], y[3], i_F, i_E, sigma_s, p, 0)


@numba.njit(cache=True, inline="always")
def pf_output(v: float, alpha_mlr: float, theta_mlr: float, p: np.ndarray, o: int) -> float:
    """One pattern-formation neuron: σ(α·α_MLR·(w_rg_pf·V − (θ + g·θ_MLR))), g = theta_mlr_gain, parameters at
    ``p[o:]``."""
    gain = p[o + P_PF_ALPHA] * alpha_mlr
    thr = p[o + P_PF_THETA] + p[o + P_THETA_MLR_GAIN] * theta_mlr
    return logistic(gain * (p[o + P_W_RG_PF] * v / PF_DIVISOR - thr))


@numba.njit(cache=True, inline="always")
def mn_output(pf: float, sn: float, p: np.ndarray, o: int) -> float:
    """One motoneuron: σ(α_MN·((w_pf_mn·PF + w_sn_mn·SN)/2 − θ_MN)) clipped to [0, 1], parameters at ``p[o:]``."""
    return mn_output_ext(pf, sn, 0.0, p, o)


@numba.njit(cache=True, inline="always")
def mn_output_ext(pf: float, sn: float, extra: float, p: np.ndarray, o: int) -> float:
    """:func:`mn_output` with a further weighted sensory input ``extra`` in the drive (e.g. foot load times its
    weight): σ(α_MN·((w_pf_mn·PF + w_sn_mn·SN + extra)/2 − θ_MN)) clipped to [0, 1]."""
    drive = (p[o + P_W_PF_MN] * pf + p[o + P_W_SN_MN] * sn + extra) / MN_DIVISOR
    mn = logistic(p[o + P_MN_ALPHA] * (drive - p[o + P_MN_THETA]))
    return min(max(mn, 0.0), 1.0)


@numba.njit(cache=True)
def cpg_layers(
    y: np.ndarray, alpha_mlr: float, theta_mlr: float, sn_F: float, sn_E: float, p: np.ndarray, out: np.ndarray
) -> None:
    """Write ``[PF_F, PF_E, MN_F, MN_E]`` into ``out`` (float64, shape (4,)) from the RG state ``y``.

    PF = σ(α·α_MLR·(w_rg_pf·V − (θ + θ_MLR))) (no sensory input at PF) and
    MN = σ(α_MN·((w_pf_mn·PF + w_sn_mn·SN)/2 − θ_MN)), then clipped to [0, 1] so that it can be used directly as a
    muscle excitation whatever the weights and offsets are.

    Args:
        y: RG state ``[V_F, q_F, V_E, q_E]``.
        alpha_mlr: α_MLR from the command (1).
        theta_mlr: θ_MLR from the command (V units).
        sn_F: flexor-side sensory neuron output SN_F (0 in open loop).
        sn_E: extensor-side sensory neuron output SN_E.
        p: packed :class:`CPGParams`.
        out: output, overwritten.
    """
    pf_f = pf_output(y[0], alpha_mlr, theta_mlr, p, 0)
    pf_e = pf_output(y[2], alpha_mlr, theta_mlr, p, 0)
    out[0] = pf_f
    out[1] = pf_e
    out[2] = mn_output(pf_f, sn_F, p, 0)
    out[3] = mn_output(pf_e, sn_E, p, 0)


@numba.njit(cache=True, inline="always")
def sn_output(phi: float, alpha: float, theta: float) -> float:
    """One sensory neuron: σ(α·(φ − θ)) for the joint angle ``phi`` (rad)."""
    return logistic(alpha * (phi - theta))


@numba.njit(cache=True)
def sensory(phi: float, p: np.ndarray, out2: np.ndarray) -> None:
    """Write ``[SN_F, SN_E]`` into ``out2`` (float64, shape (2,)) for the joint angle ``phi`` (rad).

    SN_X = σ(α_X·(φ − θ_X)) = 1/(1 + exp(α_X·(θ_X − φ))): with the default α_F > 0, θ_F = +limit, SN_F rises towards 1
    as the joint nears its flexion limit; with α_E < 0, θ_E = −limit, SN_E rises as φ decreases to the extension limit.
    """
    out2[0] = sn_output(phi, p[P_SN_ALPHA_F], p[P_SN_THETA_F])
    out2[1] = sn_output(phi, p[P_SN_ALPHA_E], p[P_SN_THETA_E])


@numba.njit(cache=True, inline="always")
def kick_currents(t: float, i_inj: float, p: np.ndarray, o: int) -> tuple[float, float]:
    """:func:`injected_currents` with the packed parameters at ``p[o:]``."""
    onset = p[o + P_KICK_ONSET]
    on = (t >= onset) & (t < onset + p[o + P_KICK_WIDTH])  # (no branch: lane loops vectorise)
    kick = p[o + P_KICK_AMPLITUDE] if on else 0.0
    return i_inj + kick, -i_inj - kick


@numba.njit(cache=True)
def injected_currents(t: float, i_inj: float, p: np.ndarray) -> tuple[float, float]:
    """Return ``(i_F, i_E)``: the mirrored command current plus the start pulse at time ``t`` (s).

    F gets ``i_inj + kick`` and E gets ``−i_inj − kick``, with kick = ``p[P_KICK_AMPLITUDE]`` for
    t in [onset, onset + width) and 0 otherwise.
    """
    return kick_currents(t, i_inj, p, 0)


@numba.njit(cache=True)
def _step_lookup(t: float, base: float, c: np.ndarray, start: int, n: int) -> float:
    value = base
    for j in range(n):
        if t >= c[start + 2 * j]:
            value = c[start + 2 * j + 1]
        else:
            break
    return value


@numba.njit(cache=True)
def mlr_values(t: float, c: np.ndarray, o: int) -> tuple[float, float, float, float]:
    """``(i_inj, sigma_s, alpha_MLR, theta_MLR)`` at time ``t`` (s) of the packed command at ``c[o:]``."""
    n_i0 = int(c[o + C_N_I0_STEPS])
    n_sig = int(c[o + C_N_SIGMA_STEPS])
    n_alpha = int(c[o + C_N_ALPHA_STEPS])
    n_theta = int(c[o + C_N_THETA_STEPS])
    start = o + C_HEADER
    i0 = _step_lookup(t, c[o + C_I0], c, start, n_i0)
    start += 2 * n_i0
    sigma_s = _step_lookup(t, c[o + C_SIGMA_S], c, start, n_sig)
    start += 2 * n_sig
    alpha = _step_lookup(t, c[o + C_ALPHA_MLR], c, start, n_alpha)
    start += 2 * n_alpha
    theta = _step_lookup(t, c[o + C_THETA_MLR], c, start, n_theta)
    i_inj = i0 + c[o + C_I_AMPLITUDE] * math.sin(2.0 * math.pi * c[o + C_I_FREQUENCY] * t + c[o + C_I_PHASE])
    return i_inj, sigma_s, alpha, theta


@numba.njit(cache=True, inline="always")
def mlr_constant(c: np.ndarray, o: int) -> bool:
    """Whether the packed command at ``c[o:]`` is constant in time (no steps, no sinusoid): then
    :func:`mlr_values` returns the same values at every ``t``, and callers may evaluate it once."""
    return (
        c[o + C_N_I0_STEPS] == 0.0
        and c[o + C_N_SIGMA_STEPS] == 0.0
        and c[o + C_N_ALPHA_STEPS] == 0.0
        and c[o + C_N_THETA_STEPS] == 0.0
        and c[o + C_I_AMPLITUDE] == 0.0
    )


@numba.njit(cache=True)
def mlr_at(t: float, c: np.ndarray, out4: np.ndarray) -> None:
    """Write ``[i_inj, sigma_s, alpha_MLR, theta_MLR]`` at time ``t`` (s) into ``out4`` from a packed command ``c``.

    ``c`` is ``MLRCommand.pack()``; the result equals ``MLRCommand.at(t)``.
    """
    out4[0], out4[1], out4[2], out4[3] = mlr_values(t, c, 0)


@numba.njit(cache=True)
def _currents(t: float, p: np.ndarray, c: np.ndarray, pulses: np.ndarray, m: np.ndarray) -> tuple[float, float, float]:
    """Open-loop total currents (command + kick + extra pulses) and σs at time t."""
    mlr_at(t, c, m)
    i_f, i_e = injected_currents(t, m[0], p)
    for j in range(pulses.shape[0]):
        if t >= pulses[j, 0] and t < pulses[j, 0] + pulses[j, 1]:
            i_f += pulses[j, 2]
            i_e += pulses[j, 3]
    return i_f, i_e, m[1]


@numba.njit(cache=True)
def _simulate_open_loop(
    p: np.ndarray,
    c: np.ndarray,
    pulses: np.ndarray,
    y0: np.ndarray,
    t0: float,
    dt: float,
    n_steps: int,
    t_rec: np.ndarray,
    y_rec: np.ndarray,
    layer_rec: np.ndarray,
    cur_rec: np.ndarray,
) -> int:
    """RK4 from ``y0``; fills the records (n_steps + 1 rows). Returns -1, or the first step index with a bad state."""
    y = np.empty(N_CPG_STATES)
    ytmp = np.empty(N_CPG_STATES)
    k1 = np.empty(N_CPG_STATES)
    k2 = np.empty(N_CPG_STATES)
    k3 = np.empty(N_CPG_STATES)
    k4 = np.empty(N_CPG_STATES)
    m = np.empty(4)
    lay = np.empty(N_LAYER_OUTPUTS)
    for j in range(N_CPG_STATES):
        y[j] = y0[j]
    half = 0.5 * dt
    for k in range(n_steps + 1):
        t = t0 + k * dt
        # record the state at t_k, with the layer outputs and currents at t_k
        i_f, i_e, ss = _currents(t, p, c, pulses, m)
        cpg_layers(y, m[2], m[3], 0.0, 0.0, p, lay)
        t_rec[k] = t
        for j in range(N_CPG_STATES):
            y_rec[k, j] = y[j]
            layer_rec[k, j] = lay[j]
        cur_rec[k, 0] = i_f
        cur_rec[k, 1] = i_e
        cur_rec[k, 2] = ss
        if k == n_steps:
            break
        # classic RK4 step t_k -> t_k + dt
        cpg_derivative(y, i_f, i_e, ss, p, k1)
        for j in range(N_CPG_STATES):
            ytmp[j] = y[j] + half * k1[j]
        i_f, i_e, ss = _currents(t + half, p, c, pulses, m)
        cpg_derivative(ytmp, i_f, i_e, ss, p, k2)
        for j in range(N_CPG_STATES):
            ytmp[j] = y[j] + half * k2[j]
        cpg_derivative(ytmp, i_f, i_e, ss, p, k3)
        for j in range(N_CPG_STATES):
            ytmp[j] = y[j] + dt * k3[j]
        i_f, i_e, ss = _currents(t + dt, p, c, pulses, m)
        cpg_derivative(ytmp, i_f, i_e, ss, p, k4)
        ok = True
        for j in range(N_CPG_STATES):
            y[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            if not math.isfinite(y[j]):
                ok = False
        if not ok:
            return k + 1
    return -1


@dataclass(frozen=True, eq=False)
class CPGTrace:
    """Record of an open-loop CPG simulation, one row per step (``len(t) = n_steps + 1``, starting at ``t0``).

    Attributes:
        t: times (s).
        V_F, q_F, V_E, q_E: RG states of the flexor and extensor half-centres (V units).
        PF_F, PF_E: pattern-formation outputs (1).
        MN_F, MN_E: motoneuron outputs, i.e. muscle excitations in [0, 1].
        i_F, i_E: total currents injected into F and E (command + kick + extra pulses, without the reciprocal
            inhibition term).
        sigma_s: the σs in force at each time (1).
        params: the parameters used.
        command: the command used.
        dt: the integration step (s).
    """

    t: np.ndarray
    V_F: np.ndarray
    q_F: np.ndarray
    V_E: np.ndarray
    q_E: np.ndarray
    PF_F: np.ndarray
    PF_E: np.ndarray
    MN_F: np.ndarray
    MN_E: np.ndarray
    i_F: np.ndarray
    i_E: np.ndarray
    sigma_s: np.ndarray
    params: CPGParams = field(repr=False)
    command: MLRCommand = field(repr=False)
    dt: float = 0.001

    @property
    def final_state(self) -> np.ndarray:
        """The last state, ``[V_F, q_F, V_E, q_E]`` (a new float64 array, usable as ``y0`` to continue)."""
        return np.array([self.V_F[-1], self.q_F[-1], self.V_E[-1], self.q_E[-1]], dtype=np.float64)


def _finite_positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"simulate_cpg: {name} must be a finite number > 0, got {value!r}")
    return value


def simulate_cpg(
    params: CPGParams,
    t_end: float,
    dt: float = 0.001,
    command: MLRCommand | None = None,
    *,
    t0: float = 0.0,
    y0: ArrayLike | None = None,
    pulses: Sequence[tuple[float, float, float, float]] = (),
) -> CPGTrace:
    """Integrate one CPG in open loop (SN = 0) with classic RK4 at the fixed step ``dt`` and record every step.

    Args:
        params: the CPG constants.
        t_end: end time (s). The run covers ``ceil((t_end − t0)/dt)`` steps, so the last recorded time is ≥ ``t_end``
            (equal when the span is a whole number of steps).
        dt: integration step (s); 1 ms gives period errors < 0.01 % for the author's parameter sets.
        command: the descending command; its σs (with its steps) replaces ``params.sigma_s``. When None, a constant
            command with ``sigma_s = params.sigma_s`` and the other defaults (i_inj = 0, α_MLR = 1, θ_MLR = 0) is used.
        t0: start time (s); the kick and all step times are absolute times.
        y0: initial state ``[V_F, q_F, V_E, q_E]``; default ``params.y0``.
        pulses: extra rectangular current pulses ``(onset s, width s, current to F, current to E)``, added to the
            command and the kick (e.g. a common-mode perturbation).

    Returns:
        The :class:`CPGTrace`.

    Raises:
        ValueError: on invalid arguments, or when the state becomes non-finite (the message gives the time).
    """
    if not isinstance(params, CPGParams):
        raise TypeError(f"simulate_cpg: params must be a CPGParams, got {type(params).__name__}")
    if command is None:
        command = MLRCommand.for_params(params)
    elif not isinstance(command, MLRCommand):
        raise TypeError(f"simulate_cpg: command must be an MLRCommand or None, got {type(command).__name__}")
    dt = _finite_positive("dt", dt)
    t0 = float(t0)
    if not math.isfinite(t0):
        raise ValueError(f"simulate_cpg: t0 must be finite, got {t0!r}")
    span = _finite_positive("t_end - t0", float(t_end) - t0)
    if dt > span * (1.0 + 1e-9):
        raise ValueError(f"simulate_cpg: dt ({dt:g} s) must not exceed the simulated span t_end - t0 ({span:g} s)")
    n_steps = max(1, math.ceil(span / dt - 1e-9))
    check_recording("simulate_cpg", f"t_end - t0 = {span:g} s at dt = {dt:g} s", n_steps + 1,
                    16 * (1 + N_CPG_STATES + N_LAYER_OUTPUTS + 3), "shorten t_end or raise dt")
    y_init = params.y0 if y0 is None else np.array(y0, dtype=np.float64)
    if y_init.shape != (N_CPG_STATES,) or not np.all(np.isfinite(y_init)):
        raise ValueError(f"simulate_cpg: y0 must be 4 finite numbers [V_F, q_F, V_E, q_E], got {y0!r}")
    pulse_arr = np.array(pulses, dtype=np.float64).reshape(-1, 4) if len(pulses) else np.zeros((0, 4))
    if not np.all(np.isfinite(pulse_arr)) or np.any(pulse_arr[:, 1] < 0.0):
        raise ValueError(f"simulate_cpg: pulses must be finite (onset, width >= 0, i_F, i_E) rows, got {pulses!r}")

    n = n_steps + 1
    t_rec = np.empty(n)
    y_rec = np.empty((n, N_CPG_STATES))
    layer_rec = np.empty((n, N_LAYER_OUTPUTS))
    cur_rec = np.empty((n, 3))
    bad = _simulate_open_loop(
        params.pack(), command.pack(), pulse_arr, y_init, t0, dt, n_steps, t_rec, y_rec, layer_rec, cur_rec
    )
    if bad >= 0:
        t_bad = t0 + bad * dt
        raise ValueError(
            f"simulate_cpg: non-finite CPG state at t = {t_bad:.6g} s (step {bad}, dt = {dt:g} s); "
            "the step is probably too large for tau_m, or the parameters are extreme"
        )
    return CPGTrace(
        t=t_rec,
        V_F=y_rec[:, S_V_F].copy(),
        q_F=y_rec[:, S_Q_F].copy(),
        V_E=y_rec[:, S_V_E].copy(),
        q_E=y_rec[:, S_Q_E].copy(),
        PF_F=layer_rec[:, O_PF_F].copy(),
        PF_E=layer_rec[:, O_PF_E].copy(),
        MN_F=layer_rec[:, O_MN_F].copy(),
        MN_E=layer_rec[:, O_MN_E].copy(),
        i_F=cur_rec[:, 0].copy(),
        i_E=cur_rec[:, 1].copy(),
        sigma_s=cur_rec[:, 2].copy(),
        params=params,
        command=command,
        dt=dt,
    )
