"""Compiled gait2de kernels (numba). One implementation of the model, called per state.

Everything the model computes is in :func:`dyn_core` (one state, addressed as a row of 2-D arrays);
:func:`dyn_one` calls it on one state, :func:`dyn_batch` loops it over a leading batch axis, and the integrators
in :mod:`nms_gym.body.integrate` and the closed loop call it per stage. Parameters arrive as the
flat vector built by :meth:`Gait2deParams.pack` (index constants in :mod:`nms_gym.body.params`).

Output buffer layout (98): xdot[0:50], grf[50:56], stick[56:76], muscle forces[76:92] (N),
joint moments[92:98] (N m).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .params import (
    M_D,
    M_FMAX,
    M_KSEE,
    M_L0,
    M_LCEOPT,
    M_PEESLACK,
    M_SEESLACK,
    NMCOL,
    NPOINTS,
    NSEG,
    OFF_MUS,
    OFF_PA,
    OFF_PB,
    S_A,
    S_B,
    S_CC,
    S_CK,
    S_CLIN,
    S_DAMP,
    S_FIXED,
    S_G,
    S_GMAX,
    S_INER,
    S_K1,
    S_K2,
    S_KPEE,
    S_MASS,
    S_MU,
    S_PEELIN,
    S_QMAX,
    S_QMIN,
    S_SEELIN,
    S_TACT,
    S_TDEACT,
    S_TRUNK,
    S_V0,
    S_VK,
    S_VMAX,
    S_W,
)

NOUT = 98
O_XDOT, O_GRF, O_STICK, O_FORCE, O_MOM = 0, 50, 56, 76, 92

# Kinematic tree: the generalised coordinates whose sum is each segment's absolute angle (-1 = none).
CHAIN = np.array(
    [[2, -1, -1, -1], [2, 3, -1, -1], [2, 3, 4, -1], [2, 3, 4, 5], [2, 6, -1, -1], [2, 6, 7, -1], [2, 6, 7, 8]],
    dtype=np.int64,
)
# For each point, the generalised coordinates its position depends on (-1 padded): hip x, y and its chain.
PT_DOFS = np.array(
    [
        [0, 1, 2, -1, -1, -1],  # 0 trunk CM
        [0, 1, 2, 3, -1, -1],  # 1 R thigh CM
        [0, 1, 2, 3, 4, -1],  # 2 R shank CM
        [0, 1, 2, 3, 4, 5],  # 3 R foot CM
        [0, 1, 2, 6, -1, -1],  # 4 L thigh CM
        [0, 1, 2, 6, 7, -1],  # 5 L shank CM
        [0, 1, 2, 6, 7, 8],  # 6 L foot CM
        [0, 1, -1, -1, -1, -1],  # 7 hip
        [0, 1, 2, 3, -1, -1],  # 8 R knee
        [0, 1, 2, 3, 4, -1],  # 9 R ankle
        [0, 1, 2, 3, 4, 5],  # 10 R heel
        [0, 1, 2, 3, 4, 5],  # 11 R toe
        [0, 1, 2, 6, -1, -1],  # 12 L knee
        [0, 1, 2, 6, 7, -1],  # 13 L ankle
        [0, 1, 2, 6, 7, 8],  # 14 L heel
        [0, 1, 2, 6, 7, 8],  # 15 L toe
    ],
    dtype=np.int64,
)
# For each point, the segments whose angle moves it (-1 padded).
PT_SEGS = np.array(
    [
        [0, -1, -1],
        [1, -1, -1],
        [1, 2, -1],
        [1, 2, 3],
        [4, -1, -1],
        [4, 5, -1],
        [4, 5, 6],
        [-1, -1, -1],
        [1, -1, -1],
        [1, 2, -1],
        [1, 2, 3],
        [1, 2, 3],
        [4, -1, -1],
        [4, 5, -1],
        [4, 5, 6],
        [4, 5, 6],
    ],
    dtype=np.int64,
)
PT_NDOF = np.array([3, 4, 5, 6, 4, 5, 6, 2, 4, 5, 6, 6, 4, 5, 6, 6], dtype=np.int64)


def _joint_only(table: np.ndarray) -> np.ndarray:
    """``table`` without the trunk DOFs 0..2 (held trunk: they have no rows), -1 padded at the end."""
    out = np.full_like(table, -1)
    for r, row in enumerate(table):
        kept = [j for j in row if j >= 3]
        out[r, : len(kept)] = kept
    return out


# The same tables for the held trunk, where only the six joint DOFs move (segment angles still use CHAIN).
CHAIN_H = _joint_only(CHAIN)
PT_DOFS_H = _joint_only(PT_DOFS)
PT_NDOF_H = (PT_DOFS_H >= 0).sum(axis=1).astype(np.int64)
CONTACT_POINTS = np.array([0, 7, 8, 9, 12, 13, 10, 11, 14, 15], dtype=np.int64)  # safety points, then heel/toe
STICK_POINTS = np.array([0, 7, 8, 9, 10, 11, 12, 13, 14, 15], dtype=np.int64)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _muscle(lce, a, lm, r, P, ek, want_jd):
    """Hill muscle ``r`` (its row offset in P): returns (normalised SEE force, dLce/dt in Lceopt/s,
    d(dLce/dt)/dLce, d(dLce/dt)/dLm). The two derivatives are computed only when ``want_jd`` (else 0).
    ``ek`` = exp(-vmax_activation_k), computed once per state by the caller.
    """
    fmax = P[r + M_FMAX]
    lceopt = P[r + M_LCEOPT]
    hill_a = P[S_A]
    b = P[S_DAMP]
    # series elastic element (normalised by Fmax); 1 N/m bidirectional linear term
    xs = lm - lce * lceopt - P[r + M_SEESLACK]
    fsee = P[S_SEELIN] * xs / fmax
    dfsee = -lceopt * P[S_SEELIN] / fmax
    if xs > 0.0:
        ksee = P[r + M_KSEE]
        fsee += ksee * xs * xs
        dfsee -= lceopt * 2.0 * ksee * xs
    # parallel elastic element
    xp = lce - P[r + M_PEESLACK]
    fpee = P[S_PEELIN] * xp * lceopt / fmax
    dfpee = P[S_PEELIN] * lceopt / fmax
    if xp > 0.0:
        fpee += P[S_KPEE] * xp * xp
        dfpee += 2.0 * P[S_KPEE] * xp
    w = P[S_W]
    z = (lce - 1.0) / w
    fiso = math.exp(-z * z)
    dfiso = -2.0 * z / w * fiso
    fce = fsee - fpee
    dfce = dfsee - dfpee
    k = P[S_VK]
    vmax = P[S_VMAX] * (1.0 - math.exp(-k * a) + a * ek)
    af = a * fiso
    if fce < af:  # concentric
        al = -b / hill_a
        be = af + b * vmax + fce / hill_a
        ga = vmax * (af - fce)
        be_f = 1.0 / hill_a  # d(beta)/dF_CE, d(gamma)/dF_CE
        ga_f = -vmax
        dbe = a * dfiso
        dga = vmax * a * dfiso
    else:  # eccentric
        c = vmax * hill_a * (P[S_GMAX] - 1.0) / (hill_a + 1.0)
        al = b
        be = P[S_GMAX] * af + b * c - fce
        ga = c * (af - fce)
        be_f = -1.0
        ga_f = -c
        dbe = P[S_GMAX] * a * dfiso
        dga = c * a * dfiso
    disc = be * be - 4.0 * al * ga
    sq = math.sqrt(disc)
    v = (-be + sq) / (2.0 * al)
    dv = 0.0
    dv_dlm = 0.0
    if want_jd:
        # implicit differentiation of al v^2 + be v + ga = 0, i.e. (2 al v + be) dv = -(v dbe + dga), 2 al v + be = sq
        if sq > 1e-300:
            dv_dfce = -(v * be_f + ga_f) / sq
            dv_fiso = -(v * dbe + dga) / sq
        else:  # double root (a = 0 and F_CE = 0): the pure-damper limit v = F_CE / b
            dv_dfce = 1.0 / b
            dv_fiso = 0.0
        dv = dv_dfce * dfce + dv_fiso
        dv_dlm = dv_dfce * (-dfsee / lceopt)  # dF_SEE/dLm = -dF_SEE/dLce / Lceopt
    return fsee, v, dv, dv_dlm


@nb.njit(cache=True, error_model="numpy", inline="always")
def row_finite(A, r, n):
    """True if A[r, :n] is finite."""
    for i in range(n):
        if not math.isfinite(A[r, i]):
            return False
    return True


# workspace layout (float64 entries) used by dyn_core. The kernel addresses ws, the inputs and the outputs by
# offset only: array views cost a reference-counted allocation each in numba (about 15 ns), as much as the
# kinematics of a whole point.
W_Q, W_QD, W_MOM, W_CS, W_SN, W_DPHI = 0, 9, 18, 24, 31, 38
W_J = 45  # (16 points, 2, 9) point Jacobians
W_POS = W_J + NPOINTS * 18  # (16, 2)
W_VEL = W_POS + NPOINTS * 2  # (16, 2)
W_ACC = W_VEL + NPOINTS * 2  # (16, 2) Jdot qdot
W_GQ = W_ACC + NPOINTS * 2  # (9) generalised forces
W_A = W_GQ + 9  # (n, n) mass matrix, then its Cholesky factor
W_Z = W_A + 81  # (n)
NWORK = W_Z + 9


@nb.njit(cache=True, error_model="numpy")
def dyn_one(x, u, M, has_M, P, out, jd, want_jd):
    """Evaluate gait2de at one state. Writes ``out`` (98) and, if ``want_jd``, the scalar Jacobians of each
    muscle's CE velocity: ``jd[i]`` = d(Lcedot_i)/dLce_i (1/s) and ``jd[16+i]`` = d(Lcedot_i)/dLm_i (1/(m s)).
    x, u, M and out must be C-contiguous (they are viewed as one-row 2-D arrays).

    Returns 0 on success, 1 if x, u or M holds a non-finite value.
    """
    return dyn_core(
        x.reshape((1, -1)), 0, u.reshape((1, -1)), 0, M.reshape((1, -1)), 0, has_M, P, out.reshape((1, -1)), 0, jd,
        want_jd, np.empty(NWORK),
    )  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def dyn_core(X, ix, U, iu, MM, im, has_M, P, OUT, io, jd, want_jd, ws):
    """:func:`dyn_one` on rows: state X[ix, :50], excitations U[iu, :16], loads MM[im, :9] (if ``has_M``),
    output OUT[io, :98]; ``jd`` (1-D) as in dyn_one; caller-provided workspace ``ws`` (NWORK floats).
    """
    if not (row_finite(X, ix, 50) and row_finite(U, iu, 16) and (not has_M or row_finite(MM, im, 9))):
        return 1
    fixed = P[S_FIXED] != 0.0
    for i in range(9):
        ws[W_Q + i] = X[ix, i]
        ws[W_QD + i] = X[ix, 9 + i]
    if fixed:
        for i in range(3):
            ws[W_Q + i] = P[S_TRUNK + i]
            ws[W_QD + i] = 0.0

    # ---- muscles and joint moments ------------------------------------------------------------------------
    for j in range(6):
        qj = ws[W_Q + 3 + j]
        m = MM[im, 3 + j] if has_M else 0.0
        qmin = P[S_QMIN + j]
        qmax = P[S_QMAX + j]
        if qj > qmax:
            m = -P[S_K2] * (qj - qmax) ** 2  # replaces M (as in gait2de.c)
        elif qj < qmin:
            m = P[S_K2] * (qj - qmin) ** 2
        m -= P[S_B] * ws[W_QD + 3 + j] + P[S_K1] * qj
        ws[W_MOM + j] = m
    tact = P[S_TACT]
    tdeact = P[S_TDEACT]
    ek = math.exp(-P[S_VK])
    for i in range(16):
        r = OFF_MUS + i * NMCOL
        lm = P[r + M_L0]
        side = 0 if i < 8 else 3
        for j in range(side, side + 3):
            lm -= P[r + M_D + j] * ws[W_Q + 3 + j]
        a = X[ix, 34 + i]
        fsee, v, dv, dvm = _muscle(X[ix, 18 + i], a, lm, r, P, ek, want_jd)
        force = fsee * P[r + M_FMAX]
        OUT[io, O_FORCE + i] = force
        for j in range(side, side + 3):
            ws[W_MOM + j] += P[r + M_D + j] * force
        OUT[io, 18 + i] = v
        if want_jd:
            jd[i] = dv
            jd[16 + i] = dvm
        ui = U[iu, i]
        OUT[io, 34 + i] = (ui - a) * (ui / tact + (1.0 - ui) / tdeact)
    for j in range(6):
        OUT[io, O_MOM + j] = ws[W_MOM + j]

    # ---- kinematics ------------------------------------------------------------------------------------------
    for k in range(NSEG):
        ph = 0.0
        dp = 0.0
        for c in range(4):
            j = CHAIN[k, c]
            if j >= 0:
                ph += ws[W_Q + j]
                dp += ws[W_QD + j]
        ws[W_DPHI + k] = dp
        ws[W_CS + k] = math.cos(ph)
        ws[W_SN + k] = math.sin(ph)
    chain = CHAIN_H if fixed else CHAIN  # the DOFs (rows of M and Q) each segment angle moves
    pdofs = PT_DOFS_H if fixed else PT_DOFS
    pndof = PT_NDOF_H if fixed else PT_NDOF
    for p in range(NPOINTS):
        jx = W_J + 18 * p  # row "x" of this point's Jacobian; row "y" is jx + 9
        px = ws[W_Q]
        py = ws[W_Q + 1]
        vx = ws[W_QD]
        vy = ws[W_QD + 1]
        ax = 0.0
        ay = 0.0
        for c in range(pndof[p]):
            j = pdofs[p, c]
            ws[jx + j] = 0.0
            ws[jx + 9 + j] = 0.0
        ws[jx] = 1.0
        ws[jx + 10] = 1.0
        for ks in range(3):
            k = PT_SEGS[p, ks]
            if k < 0:
                break
            pa = P[OFF_PA + p * NSEG + k]
            pb = P[OFF_PB + p * NSEG + k]
            c = ws[W_CS + k]
            s = ws[W_SN + k]
            rx = pa * c - pb * s
            ry = pa * s + pb * c
            px += rx
            py += ry
            for cc in range(4):
                j = chain[k, cc]
                if j < 0:
                    break
                ws[jx + j] -= ry
                ws[jx + 9 + j] += rx
            dp = ws[W_DPHI + k]
            vx -= ry * dp
            vy += rx * dp
            d2 = dp * dp
            ax -= rx * d2
            ay -= ry * d2
        ws[W_POS + 2 * p] = px
        ws[W_POS + 2 * p + 1] = py
        ws[W_VEL + 2 * p] = vx
        ws[W_VEL + 2 * p + 1] = vy
        ws[W_ACC + 2 * p] = ax
        ws[W_ACC + 2 * p + 1] = ay
    for i in range(10):
        p = STICK_POINTS[i]
        OUT[io, O_STICK + 2 * i] = ws[W_POS + 2 * p]
        OUT[io, O_STICK + 2 * i + 1] = ws[W_POS + 2 * p + 1]

    # ---- generalised forces ------------------------------------------------------------------------------------
    for j in range(9):
        ws[W_GQ + j] = 0.0
    g = P[S_G]
    for i in range(NSEG):  # gravity and velocity-product terms of each body CM (points 0..6)
        m = P[S_MASS + i]
        fx = -m * ws[W_ACC + 2 * i]
        fy = -m * g - m * ws[W_ACC + 2 * i + 1]
        jx = W_J + 18 * i
        for c in range(pndof[i]):
            j = pdofs[i, c]
            ws[W_GQ + j] += ws[jx + j] * fx + ws[jx + 9 + j] * fy
    for grf_i in range(6):
        OUT[io, O_GRF + grf_i] = 0.0
    ck = P[S_CK]
    cc_ = P[S_CC]
    clin = P[S_CLIN]
    mu = P[S_MU]
    v0 = P[S_V0]
    for ci in range(10):
        p = CONTACT_POINTS[ci]
        y = ws[W_POS + 2 * p + 1]
        d = 0.5 * (abs(y) - y)
        fy = (ck * d * d * d - clin * y) * (1.0 - cc_ * ws[W_VEL + 2 * p + 1])
        fx = -mu * fy * (2.0 / (1.0 + math.exp(-ws[W_VEL + 2 * p] / v0)) - 1.0)
        jx = W_J + 18 * p
        for c in range(pndof[p]):
            j = pdofs[p, c]
            ws[W_GQ + j] += ws[jx + j] * fx + ws[jx + 9 + j] * fy
        if ci >= 6:
            side = 0 if ci < 8 else 3
            OUT[io, O_GRF + side] += fx
            OUT[io, O_GRF + side + 1] += fy
            OUT[io, O_GRF + side + 2] += ws[W_POS + 2 * p] * fy - y * fx
    if has_M and not fixed:  # (held trunk: the trunk rows are not solved)
        for c in range(PT_NDOF[0]):  # M1, M2 act at the trunk CM
            j = PT_DOFS[0, c]
            ws[W_GQ + j] += ws[W_J + j] * MM[im, 0] + ws[W_J + 9 + j] * MM[im, 1]
        ws[W_GQ + 2] += MM[im, 2]
    for j in range(6):
        ws[W_GQ + 3 + j] += ws[W_MOM + j]

    # ---- mass matrix and solve ---------------------------------------------------------------------------------
    j0 = 3 if fixed else 0
    n = 9 - j0
    for i in range(n * n):
        ws[W_A + i] = 0.0
    for i in range(NSEG):
        m = P[S_MASS + i]
        inertia = P[S_INER + i]
        jx = W_J + 18 * i
        for r in range(pndof[i]):
            jr = pdofs[i, r]
            ar = W_A + n * (jr - j0) - j0
            jxr = ws[jx + jr]
            jyr = ws[jx + 9 + jr]
            for c in range(r + 1):
                jc = pdofs[i, c]
                ws[ar + jc] += m * (jxr * ws[jx + jc] + jyr * ws[jx + 9 + jc])
        for c1 in range(4):  # rotational inertia: s_i s_i^T over the chain of body i
            jr = chain[i, c1]
            if jr < 0:
                break
            for c2 in range(c1 + 1):  # chains are ascending: jc <= jr
                ws[W_A + n * (jr - j0) + chain[i, c2] - j0] += inertia
    # Cholesky (lower) in place, then forward/back substitution
    for c in range(n):
        rc = W_A + n * c
        s = ws[rc + c]
        for k in range(c):
            s -= ws[rc + k] * ws[rc + k]
        s = math.sqrt(s)
        ws[rc + c] = s
        for r in range(c + 1, n):
            rr = W_A + n * r
            t = ws[rr + c]
            for k in range(c):
                t -= ws[rr + k] * ws[rc + k]
            ws[rr + c] = t / s
    for r in range(n):
        rr = W_A + n * r
        t = ws[W_GQ + j0 + r]
        for k in range(r):
            t -= ws[rr + k] * ws[W_Z + k]
        ws[W_Z + r] = t / ws[rr + r]
    for r in range(n - 1, -1, -1):
        t = ws[W_Z + r]
        for k in range(r + 1, n):
            t -= ws[W_A + n * k + r] * ws[W_Z + k]
        ws[W_Z + r] = t / ws[W_A + n * r + r]
    for j in range(9):
        OUT[io, j] = ws[W_QD + j]
        OUT[io, 9 + j] = 0.0
    for r in range(n):
        OUT[io, 9 + j0 + r] = ws[W_Z + r]
    return 0


# The same function compiled inline into its callers (the batched loop and the closed loop): a call of dyn_core
# passes some fifty scalars (every array argument is a struct) and costs ~0.1 us, 8 % of an evaluation. (It shares
# dyn_core's numba cache index, harmlessly: the code is the same.) numba does not track dependencies between files:
# after editing this module, clear the caches (`make clean-cache`) or the closed loop keeps its inlined old copy.
dyn_core_inline = nb.njit(cache=True, error_model="numpy", inline="always")(dyn_core.py_func)


@nb.njit(cache=True, error_model="numpy")
def dyn_batch(X, U, MM, has_M, P, OUT, jd, want_jd):
    """Run :func:`dyn_core` over rows (``jd``: scratch, used only if ``want_jd``). Returns -1, or the first row
    whose input is non-finite."""
    ws = np.empty(NWORK)
    for n in range(X.shape[0]):
        if dyn_core_inline(X, n, U, n, MM, n if has_M else 0, has_M, P, OUT, n, jd, want_jd, ws) != 0:
            return n
    return -1


# ---- fixed-step integrators -----------------------------------------------------------------------------------
ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
METHOD_ROS2 = 0
METHOD_RK4 = 1


@nb.njit(cache=True, error_model="numpy")
def ros2_solve_body(R, ir, Kk, ik, jd, P, h):
    """Solve W k = r for the 50 body rows (r = R[ir, :50], k = Kk[ik, :50]), W = I - gamma h J_W.

    J_W is zero except in the 16 CE-length rows, where it holds each muscle's own scalar derivatives:
    d(Lcedot)/dLce (its stabilising, negative part) and d(Lcedot)/dLm times dLm/dq (the path-length coupling
    that makes the fast CE mode follow the moving joints). The other rows stay explicit (k = r). W is
    block-triangular, so the solve is a division per muscle. Any W keeps ROS2 second-order.
    """
    for i in range(18):
        Kk[ik, i] = R[ir, i]
    for i in range(34, 50):
        Kk[ik, i] = R[ir, i]
    gh = ROS2_GAMMA * h
    for i in range(16):
        base = OFF_MUS + i * NMCOL + M_D
        side = 0 if i < 8 else 3
        lm_rate = 0.0
        for j in range(side, side + 3):
            lm_rate -= P[base + j] * Kk[ik, 3 + j]
        Kk[ik, 18 + i] = (R[ir, 18 + i] + gh * jd[16 + i] * lm_rate) / (1.0 - gh * min(jd[i], 0.0))


@nb.njit(cache=True, error_model="numpy")
def _ros2_body_step(X, UT, iu0, iu1, MT, im, has_M, P, h, OUT, jd, K1, Y2, R, ws):
    """One ROS2 step (Verwer, Spee, Blom & Hundsdorfer 1999) of the body alone; X[0] is updated in place.
    X, OUT, K1, Y2, R: one-row 2-D buffers; the inputs are rows iu0, iu1 of UT and im of MT."""
    if dyn_core(X, 0, UT, iu0, MT, im, has_M, P, OUT, 0, jd, True, ws) != 0:
        return 1
    ros2_solve_body(OUT, 0, K1, 0, jd, P, h)
    for i in range(50):
        Y2[0, i] = X[0, i] + h * K1[0, i]
    if dyn_core(Y2, 0, UT, iu1, MT, im, has_M, P, OUT, 0, jd, False, ws) != 0:
        return 1
    for i in range(50):
        R[0, i] = OUT[0, i] - 2.0 * K1[0, i]
    ros2_solve_body(R, 0, Y2, 0, jd, P, h)  # Y2 now holds k2
    for i in range(50):
        X[0, i] += h * (1.5 * K1[0, i] + 0.5 * Y2[0, i])
    return 0


@nb.njit(cache=True, error_model="numpy")
def _rk4_body_step(X, UT, n, MT, im, has_M, P, h, OUT, jd, Kk, Y, ws):
    """One classical RK4 step of the body alone (inputs: rows 2n, 2n+1, 2n+2 of UT); X[0] is updated in place."""
    for i in range(50):
        Y[0, i] = X[0, i]
    for stage in range(4):
        iu = 2 * n if stage == 0 else (2 * n + 2 if stage == 3 else 2 * n + 1)
        if dyn_core(Y, 0, UT, iu, MT, im, has_M, P, OUT, 0, jd, False, ws) != 0:
            return 1
        wgt = 1.0 if (stage == 0 or stage == 3) else 2.0
        frac = 0.5 if stage < 2 else 1.0
        for i in range(50):
            Kk[0, i] += wgt * OUT[0, i]
            if stage < 3:
                Y[0, i] = X[0, i] + frac * h * OUT[0, i]
    for i in range(50):
        X[0, i] += h / 6.0 * Kk[0, i]
        Kk[0, i] = 0.0
    return 0


@nb.njit(cache=True, error_model="numpy")
def simulate_body(x, UT, MT, has_M, P, h, nsteps, nsub, method, XS, s0):
    """Integrate ``nsteps`` steps from x (in place, C-contiguous), storing every ``nsub``-th state into XS[s0 + ...].

    UT/MT hold the inputs at the step boundaries (ROS2: rows n, n+1) or half steps (RK4: rows 2n, 2n+1, 2n+2).
    Returns -1, or the index of the step at which the state became non-finite (x then holds the last finite
    state).
    """
    X = x.reshape((1, 50))
    out = np.empty((1, NOUT))
    jd = np.empty(32)
    a = np.zeros((1, 50))
    b = np.zeros((1, 50))
    c = np.zeros((1, 50))
    xprev = np.empty(50)
    ws = np.empty(NWORK)
    for n in range(nsteps):
        for i in range(50):
            xprev[i] = X[0, i]
        if method == METHOD_ROS2:
            st = _ros2_body_step(X, UT, n, n + 1, MT, n if has_M else 0, has_M, P, h, out, jd, a, b, c, ws)
        else:
            st = _rk4_body_step(X, UT, n, MT, 2 * n if has_M else 0, has_M, P, h, out, jd, a, b, ws)
        if st != 0 or not row_finite(X, 0, 50):
            for i in range(50):
                X[0, i] = xprev[i]
            return n
        if (n + 1) % nsub == 0:
            k = s0 + (n + 1) // nsub
            for i in range(50):
                XS[k, i] = X[0, i]
    return -1
