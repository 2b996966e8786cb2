"""gait2de's constitutive laws, one equation per function (van den Bogert's gait2de; equations in
``docs/notes/gait2de_model.md`` §4, §6, §7).

Each function is a scalar ``numba`` function compiled inline into the lane loops of :mod:`nms_gym.body.kernels`, so a
reader finds every equation once, next to its name, and the kernels stay vectorisable: no calls remain after
inlining, and the branches are selects (``x if c else y``). The operations and their order are those of the original
model (the reference vectors match to 2.5e-11); do not reorder them — numba does not contract ``a*b + c`` into
fused multiply-adds, so a batched and a one-state evaluation give bit-identical results.

Units: lengths in m unless normalised (``Lce`` in Lceopt, forces in Fmax, as the comments say), velocities of the
contractile element in Lceopt/s, moments in N m, forces in N.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb

from .._vmath import vexp

_INLINE = {"cache": True, "error_model": "numpy", "inline": "always"}


@nb.njit(**_INLINE)
def muscle_path_length(l0: float, d_hip: float, d_knee: float, d_ankle: float, q_hip: float, q_knee: float,
                       q_ankle: float) -> float:  # fmt: skip
    """Muscle–tendon length L_m = L0 − d_hip θ_hip − d_knee θ_knee − d_ankle θ_ankle (m): constant moment arms d (m,
    + when the muscle rotates the distal segment counter-clockwise) on the leg's joint angles θ (rad)."""
    return ((l0 - d_hip * q_hip) - d_knee * q_knee) - d_ankle * q_ankle


@nb.njit(**_INLINE)
def see_force(xs: float, linear: float, k: float, lceopt: float) -> tuple[float, float]:
    """Series elastic element: F_SEE/Fmax = linear·x_s + [x_s > 0]·k·x_s² for the elongation x_s = L_m − Lce·Lceopt −
    L_SEE,slack (m); ``linear`` is the bidirectional 1 N/m term over Fmax (1/m), ``k`` = 1/(u_max L_SEE,slack)² (1/m²).
    Returns (F_SEE/Fmax, d(F_SEE/Fmax)/dLce), Lce normalised (dx_s/dLce = −Lceopt)."""
    taut = xs > 0.0
    f = linear * xs
    f = (f + k * xs * xs) if taut else f
    df = -lceopt * linear
    df = (df - lceopt * 2.0 * k * xs) if taut else df
    return f, df


@nb.njit(**_INLINE)
def pee_force(xp: float, linear: float, k: float) -> tuple[float, float]:
    """Parallel elastic element: F_PEE/Fmax = linear·x_p + [x_p > 0]·k·x_p² for x_p = Lce − L_PEE,slack (Lceopt units);
    ``linear`` = 1 N/m · Lceopt/Fmax, ``k`` = k_PEE. Returns (F_PEE/Fmax, its derivative with respect to Lce)."""
    stretched = xp > 0.0
    f = linear * xp
    f = (f + k * xp * xp) if stretched else f
    df = (linear + 2.0 * k * xp) if stretched else linear
    return f, df


@nb.njit(**_INLINE)
def force_length(lce: float, inv_width: float) -> tuple[float, float]:
    """Isometric force–length relation F_iso = exp(−((Lce − 1)/W)²) (Lce in Lceopt, W = 0.56 for every muscle),
    and dF_iso/dLce."""
    z = (lce - 1.0) * inv_width
    fiso = vexp(-z * z)
    return fiso, -2.0 * z * inv_width * fiso


@nb.njit(**_INLINE)
def max_shortening_velocity(a: float, vmax0: float, k: float, exp_minus_k: float) -> float:
    """V_max = V_max0·(1 − e^(−k a) + a e^(−k)) (Lceopt/s): the activation scaling of Chow & Darling 1999 (k = 3.82),
    0 at a = 0 and V_max0 at a = 1; ``exp_minus_k`` = e^(−k)."""
    return vmax0 * (1.0 - vexp(-k * a) + a * exp_minus_k)


class HillConstants(NamedTuple):
    """Muscle constants shared by all 16 muscles, with the divisions done once (a vector divide costs ~10 multiplies,
    so no lane loop divides by a constant)."""

    hill_a: float  # Hill's a/Fmax (1)
    inv_hill_a: float
    gmax: float  # eccentric force asymptote (Fmax units)
    damping: float  # b, parallel damping (Fmax per Lceopt/s)
    inv_damping: float
    ecc: float  # A (g_max − 1)/(A + 1): c = V_max·ecc
    alpha_conc: float  # α of the concentric quadratic, −b/A
    half_inv_alpha_conc: float  # 1/(2α), concentric
    half_inv_alpha_ecc: float  # 1/(2α), eccentric (α = b)


@nb.njit(**_INLINE)
def hill_constants(hill_a: float, gmax: float, damping: float) -> HillConstants:
    """The :class:`HillConstants` of Hill's a/Fmax, g_max and the parallel damping b."""
    inv_hill_a = 1.0 / hill_a
    alpha_conc = -damping * inv_hill_a
    return HillConstants(hill_a, inv_hill_a, gmax, damping, 1.0 / damping, hill_a * (gmax - 1.0) / (hill_a + 1.0),
                         alpha_conc, 0.5 / alpha_conc, 0.5 / damping)  # fmt: skip


@nb.njit(**_INLINE)
def ce_velocity(fce: float, a: float, fiso: float, dfiso: float, vmax: float,
                hc: HillConstants) -> tuple[float, float, float]:  # fmt: skip
    """Contractile-element velocity v = dLce/dt (Lceopt/s) from Hill's force–velocity relation with a parallel damper
    b (``hc.damping``, Fmax per Lceopt/s), solved in closed form for v.

    Concentric (F_CE < a F_iso): F_CE = a F_iso (V_max + v)/(V_max − v/A) + b v; eccentric: F_CE =
    a F_iso (g_max v + c)/(v + c) + b v with c = V_max·A (g_max − 1)/(A + 1) (slope continuous at v = 0). Both give
    α v² + β v + γ = 0, and v = (−β + √(β² − 4αγ))/(2α).

    Returns (v, ∂v/∂F_CE, ∂v/∂F_iso · dF_iso/dLce) by implicit differentiation ((2αv + β) dv = −(v dβ + dγ), where
    2αv + β = √disc); at a double root (a = 0 and F_CE = 0) the pure-damper limit v = F_CE/b.
    """
    af = a * fiso
    conc = fce < af
    c = vmax * hc.ecc
    al = hc.alpha_conc if conc else hc.damping
    be = (af + hc.damping * vmax + fce * hc.inv_hill_a) if conc else (hc.gmax * af + hc.damping * c - fce)
    ga = (vmax * (af - fce)) if conc else (c * (af - fce))
    be_f = hc.inv_hill_a if conc else -1.0  # dβ/dF_CE, dγ/dF_CE
    ga_f = -vmax if conc else -c
    dbe = (a * dfiso) if conc else (hc.gmax * a * dfiso)
    dga = (vmax * a * dfiso) if conc else (c * a * dfiso)
    disc = be * be - 4.0 * al * ga
    sq = math.sqrt(disc)
    v = (sq - be) * (hc.half_inv_alpha_conc if conc else hc.half_inv_alpha_ecc)
    simple = sq > 1e-300
    i_sq = 1.0 / sq
    dv_dfce = (-(v * be_f + ga_f) * i_sq) if simple else hc.inv_damping
    dv_fiso = (-(v * dbe + dga) * i_sq) if simple else 0.0
    return v, dv_dfce, dv_fiso


@nb.njit(**_INLINE)
def activation_rate(u: float, a: float, inv_t_act: float, inv_t_deact: float) -> float:
    """Activation dynamics da/dt = (u − a)·(u/T_act + (1 − u)/T_deact) (1/s), excitation u and active state a
    normalised (not clipped)."""
    return (u - a) * (u * inv_t_act + (1.0 - u) * inv_t_deact)


@nb.njit(**_INLINE)
def passive_joint_moment(q: float, qd: float, m_extra: float, q_min: float, q_max: float, k1: float, k2: float,
                         damping: float) -> float:  # fmt: skip
    """Passive moment on a joint DOF (N m) at angle ``q`` (rad) and speed ``qd`` (rad/s): beyond the range of motion
    the quadratic limit −k2 (q − q_max)² or +k2 (q − q_min)², which *replaces* the extra moment ``m_extra`` (as the
    original gait2de.c does), then − damping·q̇ − k1·q (k1 about q = 0)."""
    dmax = q - q_max
    dmin = q - q_min
    m = (-k2 * (dmax * dmax)) if q > q_max else ((k2 * (dmin * dmin)) if q < q_min else m_extra)
    return m - (damping * qd + k1 * q)


@nb.njit(**_INLINE)
def contact_point_force(y: float, vx: float, vy: float, k: float, c: float, linear: float, mu: float,
                        v0: float) -> tuple[float, float]:  # fmt: skip
    """Ground reaction on one contact point at height ``y`` (m) with velocity (``vx``, ``vy``) (m/s) (Ackermann & van
    den Bogert 2010): penetration d = (|y| − y)/2, F_y = (k d³ − linear·y)(1 − c ẏ) (the 1 N/m ``linear`` term acts in
    the air too) and friction F_x = −μ F_y (2/(1 + e^(−ẋ/v0)) − 1) = −μ F_y tanh(ẋ/2v0). Returns (F_x, F_y) (N)."""
    d = 0.5 * (abs(y) - y)
    fy = (k * d * d * d - linear * y) * (1.0 - c * vy)
    return -mu * fy * (2.0 / (1.0 + vexp(-vx / v0)) - 1.0), fy


@nb.njit(**_INLINE)
def contact_friction_damping(y: float, vx: float, vy: float, k: float, c: float, linear: float, mu: float,
                             v0: float) -> float:  # fmt: skip
    """The damping that :func:`contact_point_force`'s friction exerts at fixed F_y, as the secant
    d = −F_x/ẋ = μ F_y tanh(z)/(2 v0 z), z = ẋ/(2 v0) (N s/m; μ F_y/(2 v0) at ẋ = 0, where it equals the slope
    −∂F_x/∂ẋ), clipped at 0 (below 0 only where F_y < 0: the point in the air, or leaving the ground fast). The
    integrator's W for a free body in contact uses it (:mod:`nms_gym.body.integrate`): unlike the slope, which
    vanishes while the point slides (slip speed ≫ v0), the secant keeps the friction implicit as a foot slides back into
    stick, where the slope rises from 0 to μ F_y/(2 v0) within one step (the CPG walker's push-off toe: with the
    slope it slid on at μ F_y instead of sticking, 0.029 rad of joint-angle error at 1 ms on the walker of
    ``research/walk/walk_tuned_v1.json``; with the secant 0.0079)."""
    d = 0.5 * (abs(y) - y)
    fy = (k * d * d * d - linear * y) * (1.0 - c * vy)
    z = 0.5 * vx / v0
    s = 2.0 / (1.0 + vexp(-vx / v0)) - 1.0  # tanh(z), as contact_point_force evaluates it
    r = 1.0 - z * z / 3.0 if abs(z) < 1e-3 else s / z  # tanh(z)/z (its series where the quotient loses digits)
    return max(mu * fy * r * (0.5 / v0), 0.0)
