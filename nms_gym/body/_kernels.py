"""Compiled gait2de kernels (numba). One implementation of the model, written over lanes.

Everything the model computes is in :func:`_dyn_lanes_impl`: the states of a block are the columns ("lanes") of
2-D arrays (one row per state entry), and every stage is a loop over the lanes, which LLVM vectorises.
:func:`dyn_lanes` compiles it for a run-time lane count (blocks of :data:`LANES` states), :func:`dyn_lane1` for one
lane (scalar code); :func:`dyn_one`, :func:`dyn_batch`, the integrators in :mod:`nms_gym.body.integrate` and the
closed loop call those two. Parameters arrive as the flat vector built by :meth:`Gait2deParams.pack` (index
constants in :mod:`nms_gym.body.params`).

Output buffer layout (98): xdot[0:50], grf[50:56], stick[56:76], muscle forces[76:92] (N),
joint moments[92:98] (N m).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .._vmath import vexp, vsincos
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
PT_VEL = np.isin(np.arange(NPOINTS), CONTACT_POINTS)  # points whose velocity is needed (contact friction, damping)
PT_ACC = np.arange(NPOINTS) < NSEG  # points whose Jdot qdot is needed (the body centres of mass)


def _jacobian_rows() -> tuple[np.ndarray, int]:
    """Row of the x component of d(point p)/d(q_j) in the work block (the y component is the next row), -1 where
    point p does not depend on q_j; and the number of rows. Only the non-zero columns are stored."""
    rows = np.full((NPOINTS, 9), -1, dtype=np.int64)
    r = 0
    for p in range(NPOINTS):
        for c in range(PT_NDOF[p]):
            rows[p, PT_DOFS[p, c]] = r
            r += 2
    return rows, r


# Work block layout (rows of a (NWORK, lanes) array; each row holds one quantity for every lane). The kernel
# addresses its arrays by row and lane only: array views cost a reference-counted allocation each in numba.
W_Q, W_QD, W_MOM, W_CS, W_SN, W_DPHI, W_PH = 0, 9, 18, 24, 31, 38, 45  # q (9), qdot (9), joint moments (6), segs
W_RX, W_RY, W_FX, W_FY = 52, 53, 54, 55  # per-segment / per-point temporaries
W_POS = 56  # (16 points, x y)
W_VEL = W_POS + 2 * NPOINTS
W_ACC = W_VEL + 2 * NPOINTS  # Jdot qdot
W_GQ = W_ACC + 2 * NPOINTS  # (9) generalised forces
W_A = W_GQ + 9  # (n, n) mass matrix, then its Cholesky factor
W_Z = W_A + 81  # (n) accelerations
_JROWS, _NJ = _jacobian_rows()
W_J = W_Z + 9
JROW = _JROWS + W_J  # the point Jacobians' rows
NWORK = W_J + _NJ
LANES = 64  # states per block in the batched kernels (a work block is then NWORK * 64 * 8 bytes)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _muscle_lanes(X, U, P, OUT, JD, want_jd, WS, nl):
    """The 16 Hill muscles of ``nl`` lanes: SEE forces (OUT), their joint moments (added to WS[W_MOM]), CE velocities
    and activation rates (OUT) and, if ``want_jd``, the CE-velocity Jacobians (JD)."""
    # Divisions are the bottleneck of the vectorised muscle loop (a vector divide takes as long as ~10 multiplies),
    # so every divisor that is the same for all lanes is inverted once, outside the lane loops.
    i_tact = 1.0 / P[S_TACT]
    i_tdeact = 1.0 / P[S_TDEACT]
    ek = math.exp(-P[S_VK])
    hill_a = P[S_A]
    i_hill_a = 1.0 / hill_a
    bd = P[S_DAMP]
    i_bd = 1.0 / bd
    i_w = 1.0 / P[S_W]
    kpee = P[S_KPEE]
    vk = P[S_VK]
    vmax0 = P[S_VMAX]
    gmax = P[S_GMAX]
    ecc = hill_a * (gmax - 1.0) / (hill_a + 1.0)  # eccentric asymptote constant: c = vmax * ecc
    al_c = -bd * i_hill_a  # quadratic's leading coefficient, concentric / eccentric, and 1 / (2 al)
    i2al_c = 0.5 / al_c
    i2al_e = 0.5 / bd
    for i in range(16):
        r = OFF_MUS + i * NMCOL
        fmax = P[r + M_FMAX]
        lceopt = P[r + M_LCEOPT]
        seeslack = P[r + M_SEESLACK]
        peeslack = P[r + M_PEESLACK]
        ksee = P[r + M_KSEE]
        l0 = P[r + M_L0]
        see_lin = P[S_SEELIN] / fmax  # the 1 N/m linear terms, normalised by Fmax
        pee_lin = P[S_PEELIN] * lceopt / fmax
        i_lceopt = 1.0 / lceopt
        j0 = 0 if i < 8 else 3  # the leg's hip, knee, ankle
        d0 = P[r + M_D + j0]
        d1 = P[r + M_D + j0 + 1]
        d2 = P[r + M_D + j0 + 2]
        for b0 in range(nl):
            b = nb.uint64(b0)
            lm = ((l0 - d0 * WS[W_Q + 3 + j0, b]) - d1 * WS[W_Q + 4 + j0, b]) - d2 * WS[W_Q + 5 + j0, b]
            lce = X[18 + i, b]
            a = X[34 + i, b]
            # series elastic element (normalised by Fmax)
            xs = lm - lce * lceopt - seeslack
            taut = xs > 0.0
            fsee = see_lin * xs
            fsee = (fsee + ksee * xs * xs) if taut else fsee
            dfsee = -lceopt * see_lin
            dfsee = (dfsee - lceopt * 2.0 * ksee * xs) if taut else dfsee
            # parallel elastic element
            xp = lce - peeslack
            stretched = xp > 0.0
            fpee = pee_lin * xp
            fpee = (fpee + kpee * xp * xp) if stretched else fpee
            dfpee = (pee_lin + 2.0 * kpee * xp) if stretched else pee_lin
            z = (lce - 1.0) * i_w
            fiso = vexp(-z * z)
            dfiso = -2.0 * z * i_w * fiso
            fce = fsee - fpee
            dfce = dfsee - dfpee
            vmax = vmax0 * (1.0 - vexp(-vk * a) + a * ek)
            af = a * fiso
            # CE velocity: the root of al v^2 + be v + ga = 0 (Hill's hyperbola, concentric if F_CE < a F_iso)
            conc = fce < af
            c = vmax * ecc
            al = al_c if conc else bd
            be = (af + bd * vmax + fce * i_hill_a) if conc else (gmax * af + bd * c - fce)
            ga = (vmax * (af - fce)) if conc else (c * (af - fce))
            be_f = i_hill_a if conc else -1.0  # d(beta)/dF_CE, d(gamma)/dF_CE
            ga_f = -vmax if conc else -c
            dbe = (a * dfiso) if conc else (gmax * a * dfiso)
            dga = (vmax * a * dfiso) if conc else (c * a * dfiso)
            disc = be * be - 4.0 * al * ga
            sq = math.sqrt(disc)
            v = (sq - be) * (i2al_c if conc else i2al_e)
            # implicit differentiation: (2 al v + be) dv = -(v dbe + dga) with 2 al v + be = sq; at a double root
            # (a = 0 and F_CE = 0) the pure-damper limit v = F_CE / b
            simple = sq > 1e-300
            i_sq = 1.0 / sq
            dv_dfce = (-(v * be_f + ga_f) * i_sq) if simple else i_bd
            dv_fiso = (-(v * dbe + dga) * i_sq) if simple else 0.0
            force = fsee * fmax
            OUT[O_FORCE + i, b] = force
            WS[W_MOM + j0, b] += d0 * force
            WS[W_MOM + j0 + 1, b] += d1 * force
            WS[W_MOM + j0 + 2, b] += d2 * force
            OUT[18 + i, b] = v
            if want_jd:
                JD[i, b] = dv_dfce * dfce + dv_fiso
                JD[16 + i, b] = dv_dfce * (-dfsee * i_lceopt)  # dF_SEE/dLm = -dF_SEE/dLce / Lceopt
            ui = U[i, b]
            OUT[34 + i, b] = (ui - a) * (ui * i_tact + (1.0 - ui) * i_tdeact)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _dyn_lanes_impl(X, U, MM, has_M, P, OUT, JD, want_jd, WS, BAD, nl, full):
    """gait2de at the ``nl`` states in columns ``0 .. nl-1`` ("lanes") of the blocks: X (≥50, ·) states,
    U (16, ·) excitations, MM (9, ·) loads (read only if ``has_M``), OUT (98, ·) outputs, JD (32, ·) CE-velocity
    Jacobians (if ``want_jd``: JD[i] = d(Lcedot_i)/dLce_i in 1/s, JD[16+i] = d(Lcedot_i)/dLm_i in 1/(m s)),
    WS (NWORK, ·) work block, BAD (·): 0 where the lane's inputs are finite, NaN where not (the lane's outputs are
    then meaningless). ``full`` False: only the muscle outputs (SEE forces, CE velocities, activation rates) and the
    joint moments are written (the rest of OUT is left as it was). Every stage is a loop over the lanes, which LLVM
    vectorises (no calls, selects only).
    """
    fixed = P[S_FIXED] != 0.0
    # ---- inputs ------------------------------------------------------------------------------------------------
    for b0 in range(nl):
        BAD[nb.uint64(b0)] = 0.0
    for i in range(50):
        for b0 in range(nl):
            b = nb.uint64(b0)
            BAD[b] += X[i, b] * 0.0  # 0 for a finite entry, NaN for inf or NaN
    for i in range(16):
        for b0 in range(nl):
            b = nb.uint64(b0)
            BAD[b] += U[i, b] * 0.0
    if has_M:
        for i in range(9):
            for b0 in range(nl):
                b = nb.uint64(b0)
                BAD[b] += MM[i, b] * 0.0
    for i in range(9):
        held = fixed and i < 3
        pt = P[S_TRUNK + i] if held else 0.0
        for b0 in range(nl):
            b = nb.uint64(b0)
            WS[W_Q + i, b] = pt if held else X[i, b]
            WS[W_QD + i, b] = 0.0 if held else X[9 + i, b]

    # ---- joint moments (passive limits) and muscles ------------------------------------------------------------
    k1 = P[S_K1]
    k2 = P[S_K2]
    bj = P[S_B]
    for j in range(6):
        qmin = P[S_QMIN + j]
        qmax = P[S_QMAX + j]
        for b0 in range(nl):
            b = nb.uint64(b0)
            WS[W_MOM + j, b] = MM[3 + j, b] if has_M else 0.0
        for b0 in range(nl):
            b = nb.uint64(b0)
            qj = WS[W_Q + 3 + j, b]
            dmax = qj - qmax
            dmin = qj - qmin
            m = WS[W_MOM + j, b]
            m = (-k2 * (dmax * dmax)) if qj > qmax else ((k2 * (dmin * dmin)) if qj < qmin else m)  # replaces M
            WS[W_MOM + j, b] = m - (bj * WS[W_QD + 3 + j, b] + k1 * qj)
    _muscle_lanes(X, U, P, OUT, JD, want_jd, WS, nl)
    for j in range(6):
        for b0 in range(nl):
            b = nb.uint64(b0)
            OUT[O_MOM + j, b] = WS[W_MOM + j, b]
    if not full:  # the muscle outputs only (SEE forces, CE velocities, activation rates, joint moments)
        return

    # ---- kinematics ------------------------------------------------------------------------------------------
    for k in range(NSEG):
        for b0 in range(nl):
            b = nb.uint64(b0)
            WS[W_PH + k, b] = 0.0
            WS[W_DPHI + k, b] = 0.0
        for cc in range(4):
            j = CHAIN[k, cc]
            if j < 0:
                break
            for b0 in range(nl):
                b = nb.uint64(b0)
                WS[W_PH + k, b] += WS[W_Q + j, b]
                WS[W_DPHI + k, b] += WS[W_QD + j, b]
        for b0 in range(nl):
            b = nb.uint64(b0)
            WS[W_SN + k, b], WS[W_CS + k, b] = vsincos(WS[W_PH + k, b])
    chain = CHAIN_H if fixed else CHAIN  # the DOFs (rows of M and Q) each segment angle moves
    pdofs = PT_DOFS_H if fixed else PT_DOFS
    pndof = PT_NDOF_H if fixed else PT_NDOF
    for p in range(NPOINTS):
        rp = W_POS + 2 * p
        rv = W_VEL + 2 * p
        ra = W_ACC + 2 * p
        for b0 in range(nl):
            b = nb.uint64(b0)
            WS[rp, b] = WS[W_Q, b]
            WS[rp + 1, b] = WS[W_Q + 1, b]
            WS[rv, b] = WS[W_QD, b]
            WS[rv + 1, b] = WS[W_QD + 1, b]
            WS[ra, b] = 0.0
            WS[ra + 1, b] = 0.0
        for c in range(pndof[p]):
            j = pdofs[p, c]
            jx = JROW[p, j]
            for b0 in range(nl):
                b = nb.uint64(b0)
                WS[jx, b] = 1.0 if j == 0 else 0.0  # d(x)/d(hip x) = 1
                WS[jx + 1, b] = 1.0 if j == 1 else 0.0  # d(y)/d(hip y) = 1
        for ks in range(3):
            k = PT_SEGS[p, ks]
            if k < 0:
                break
            pa = P[OFF_PA + p * NSEG + k]
            pb = P[OFF_PB + p * NSEG + k]
            for b0 in range(nl):
                b = nb.uint64(b0)
                cs = WS[W_CS + k, b]
                sn = WS[W_SN + k, b]
                rx = pa * cs - pb * sn
                ry = pa * sn + pb * cs
                WS[W_RX, b] = rx
                WS[W_RY, b] = ry
                WS[rp, b] += rx
                WS[rp + 1, b] += ry
            if PT_VEL[p]:  # velocities and Jdot qdot only of the points whose value something reads
                for b0 in range(nl):
                    b = nb.uint64(b0)
                    dp = WS[W_DPHI + k, b]
                    WS[rv, b] -= WS[W_RY, b] * dp
                    WS[rv + 1, b] += WS[W_RX, b] * dp
            if PT_ACC[p]:
                for b0 in range(nl):
                    b = nb.uint64(b0)
                    dp = WS[W_DPHI + k, b]
                    dp2 = dp * dp
                    WS[ra, b] -= WS[W_RX, b] * dp2
                    WS[ra + 1, b] -= WS[W_RY, b] * dp2
            for cc in range(4):
                j = chain[k, cc]
                if j < 0:
                    break
                jx = JROW[p, j]
                for b0 in range(nl):
                    b = nb.uint64(b0)
                    WS[jx, b] -= WS[W_RY, b]
                    WS[jx + 1, b] += WS[W_RX, b]
    for i in range(10):
        rp = W_POS + 2 * STICK_POINTS[i]
        for b0 in range(nl):
            b = nb.uint64(b0)
            OUT[O_STICK + 2 * i, b] = WS[rp, b]
            OUT[O_STICK + 2 * i + 1, b] = WS[rp + 1, b]

    # ---- generalised forces ------------------------------------------------------------------------------------
    for j in range(9):
        for b0 in range(nl):
            WS[W_GQ + j, nb.uint64(b0)] = 0.0
    g = P[S_G]
    for i in range(NSEG):  # gravity and velocity-product terms of each body CM (points 0..6)
        m = P[S_MASS + i]
        ra = W_ACC + 2 * i
        for b0 in range(nl):
            b = nb.uint64(b0)
            WS[W_FX, b] = -m * WS[ra, b]
            WS[W_FY, b] = -m * g - m * WS[ra + 1, b]
        for c in range(pndof[i]):
            j = pdofs[i, c]
            jx = JROW[i, j]
            for b0 in range(nl):
                b = nb.uint64(b0)
                WS[W_GQ + j, b] += WS[jx, b] * WS[W_FX, b] + WS[jx + 1, b] * WS[W_FY, b]
    for k in range(6):
        for b0 in range(nl):
            OUT[O_GRF + k, nb.uint64(b0)] = 0.0
    ck = P[S_CK]
    cc_ = P[S_CC]
    clin = P[S_CLIN]
    mu = P[S_MU]
    v0 = P[S_V0]
    for ci in range(10):
        p = CONTACT_POINTS[ci]
        rp = W_POS + 2 * p
        rv = W_VEL + 2 * p
        for b0 in range(nl):
            b = nb.uint64(b0)
            y = WS[rp + 1, b]
            d = 0.5 * (abs(y) - y)
            fy = (ck * d * d * d - clin * y) * (1.0 - cc_ * WS[rv + 1, b])
            WS[W_FY, b] = fy
            WS[W_FX, b] = -mu * fy * (2.0 / (1.0 + vexp(-WS[rv, b] / v0)) - 1.0)
        for c in range(pndof[p]):
            j = pdofs[p, c]
            jx = JROW[p, j]
            for b0 in range(nl):
                b = nb.uint64(b0)
                WS[W_GQ + j, b] += WS[jx, b] * WS[W_FX, b] + WS[jx + 1, b] * WS[W_FY, b]
        if ci >= 6:
            o = O_GRF + (0 if ci < 8 else 3)
            for b0 in range(nl):
                b = nb.uint64(b0)
                fx = WS[W_FX, b]
                fy = WS[W_FY, b]
                OUT[o, b] += fx
                OUT[o + 1, b] += fy
                OUT[o + 2, b] += WS[rp, b] * fy - WS[rp + 1, b] * fx
    if has_M and not fixed:  # (held trunk: the trunk rows are not solved)
        for c in range(PT_NDOF[0]):  # M1, M2 act at the trunk CM
            j = PT_DOFS[0, c]
            jx = JROW[0, j]
            for b0 in range(nl):
                b = nb.uint64(b0)
                WS[W_GQ + j, b] += WS[jx, b] * MM[0, b] + WS[jx + 1, b] * MM[1, b]
        for b0 in range(nl):
            b = nb.uint64(b0)
            WS[W_GQ + 2, b] += MM[2, b]
    for j in range(6):
        for b0 in range(nl):
            b = nb.uint64(b0)
            WS[W_GQ + 3 + j, b] += WS[W_MOM + j, b]

    # ---- mass matrix and solve ---------------------------------------------------------------------------------
    j0 = 3 if fixed else 0
    n = 9 - j0
    for i in range(n * n):
        for b0 in range(nl):
            WS[W_A + i, nb.uint64(b0)] = 0.0
    for i in range(NSEG):
        m = P[S_MASS + i]
        inertia = P[S_INER + i]
        for r in range(pndof[i]):
            jr = pdofs[i, r]
            jxr = JROW[i, jr]
            for c in range(r + 1):
                jc = pdofs[i, c]
                jxc = JROW[i, jc]
                ar = W_A + n * (jr - j0) + jc - j0
                for b0 in range(nl):
                    b = nb.uint64(b0)
                    WS[ar, b] += m * (WS[jxr, b] * WS[jxc, b] + WS[jxr + 1, b] * WS[jxc + 1, b])
        for c1 in range(4):  # rotational inertia: s_i s_i^T over the chain of body i
            jr = chain[i, c1]
            if jr < 0:
                break
            for c2 in range(c1 + 1):  # chains are ascending: jc <= jr
                ar = W_A + n * (jr - j0) + chain[i, c2] - j0
                for b0 in range(nl):
                    WS[ar, nb.uint64(b0)] += inertia
    # Cholesky (lower) in place, keeping the reciprocals of the diagonal; then forward and back substitution
    for c in range(n):
        rc = W_A + n * c
        for k in range(c):
            for b0 in range(nl):
                b = nb.uint64(b0)
                WS[rc + c, b] -= WS[rc + k, b] * WS[rc + k, b]
        for b0 in range(nl):
            b = nb.uint64(b0)
            WS[rc + c, b] = 1.0 / math.sqrt(WS[rc + c, b])
        for r in range(c + 1, n):
            rr = W_A + n * r
            for k in range(c):
                for b0 in range(nl):
                    b = nb.uint64(b0)
                    WS[rr + c, b] -= WS[rr + k, b] * WS[rc + k, b]
            for b0 in range(nl):
                b = nb.uint64(b0)
                WS[rr + c, b] *= WS[rc + c, b]
    for r in range(n):
        rr = W_A + n * r
        for b0 in range(nl):
            b = nb.uint64(b0)
            WS[W_Z + r, b] = WS[W_GQ + j0 + r, b]
        for k in range(r):
            for b0 in range(nl):
                b = nb.uint64(b0)
                WS[W_Z + r, b] -= WS[rr + k, b] * WS[W_Z + k, b]
        for b0 in range(nl):
            b = nb.uint64(b0)
            WS[W_Z + r, b] *= WS[rr + r, b]
    for r in range(n - 1, -1, -1):
        for k in range(r + 1, n):
            ak = W_A + n * k + r
            for b0 in range(nl):
                b = nb.uint64(b0)
                WS[W_Z + r, b] -= WS[ak, b] * WS[W_Z + k, b]
        for b0 in range(nl):
            b = nb.uint64(b0)
            WS[W_Z + r, b] *= WS[W_A + n * r + r, b]
    for j in range(9):
        for b0 in range(nl):
            b = nb.uint64(b0)
            OUT[j, b] = WS[W_QD + j, b]
            OUT[9 + j, b] = 0.0 if j < j0 else WS[W_Z + j - j0, b]


# The batched kernels call the implementation with a run-time lane count (blocks of LANES states: vector code);
# the one-state kernels call the same implementation with the constant 1, which LLVM turns into straight-line
# scalar code. Both compute every lane with the same IEEE operations in the same order (numba does not contract
# a*b+c into fused multiply-adds), so a state gives bit-identical results whichever way it is evaluated. numba
# does not track dependencies between files: after editing the implementation, clear the caches
# (`make clean-cache`) or callers in other modules keep an inlined old copy.
@nb.njit(cache=True, error_model="numpy")
def dyn_lanes(X, U, MM, has_M, P, OUT, JD, want_jd, WS, BAD, nl, full=True):
    """:func:`_dyn_lanes_impl` on ``nl`` lanes (vectorised)."""
    _dyn_lanes_impl(X, U, MM, has_M, P, OUT, JD, want_jd, WS, BAD, nl, full)


@nb.njit(cache=True, error_model="numpy")
def dyn_lane1(X, U, MM, has_M, P, OUT, JD, want_jd, WS, BAD, full=True):
    """:func:`_dyn_lanes_impl` on lane 0 only (scalar code)."""
    _dyn_lanes_impl(X, U, MM, has_M, P, OUT, JD, want_jd, WS, BAD, 1, full)


@nb.njit(cache=True, error_model="numpy")
def dyn_one(x, u, M, has_M, P, out, jd, want_jd):
    """Evaluate gait2de at one state. Writes ``out`` (98) and, if ``want_jd``, the scalar Jacobians of each
    muscle's CE velocity: ``jd[i]`` = d(Lcedot_i)/dLce_i (1/s) and ``jd[16+i]`` = d(Lcedot_i)/dLm_i (1/(m s)).
    x, u, M and out must be C-contiguous (they are viewed as one-lane blocks).

    Returns 0 on success, 1 if x, u or M holds a non-finite value.
    """
    jdb = np.empty((32, 1))
    bad = np.empty(1)
    dyn_lane1(x.reshape((50, 1)), u.reshape((16, 1)), M.reshape((9, 1)), has_M, P, out.reshape((NOUT, 1)), jdb,
              want_jd, np.empty((NWORK, 1)), bad)  # fmt: skip
    if want_jd:
        for i in range(32):
            jd[i] = jdb[i, 0]
    return 0 if bad[0] == 0.0 else 1


@nb.njit(cache=True, error_model="numpy", inline="always")
def _block_scratch():
    """The blocks of one :func:`dyn_lanes` call on LANES states: (X, U, M (zeros), OUT, JD, WS, BAD)."""
    return (np.empty((50, LANES)), np.empty((16, LANES)), np.zeros((9, LANES)), np.empty((NOUT, LANES)),
            np.empty((32, LANES)), np.empty((NWORK, LANES)), np.empty(LANES))  # fmt: skip


@nb.njit(cache=True, error_model="numpy", inline="always")
def _load_block(X, U, MM, has_M, e0, nl, xb, ub, mb):
    """Rows ``e0 .. e0+nl-1`` of X (n, 50), U (n, 16) and, if ``has_M``, MM (n, 9) into the columns of the blocks."""
    for b in range(nl):
        for i in range(50):
            xb[i, b] = X[e0 + b, i]
        for i in range(16):
            ub[i, b] = U[e0 + b, i]
        if has_M:
            for i in range(9):
                mb[i, b] = MM[e0 + b, i]


@nb.njit(cache=True, error_model="numpy")
def dyn_batch(X, U, MM, has_M, P, OUT, jd, want_jd):
    """gait2de at every row of X (n, 50), U (n, 16), MM (n, 9) (if ``has_M``) into OUT (n, 98), in blocks of
    LANES states (``jd``: unused, kept for the signature). Returns -1, or the first row whose input is
    non-finite (every row is evaluated)."""
    n = X.shape[0]
    xb, ub, mb, ob, jdb, ws, bad = _block_scratch()
    first = -1
    for e0 in range(0, n, LANES):
        nl = min(LANES, n - e0)
        _load_block(X, U, MM, has_M, e0, nl, xb, ub, mb)
        dyn_lanes(xb, ub, mb, has_M, P, ob, jdb, want_jd, ws, bad, nl)
        for b in range(nl):
            for i in range(NOUT):
                OUT[e0 + b, i] = ob[i, b]
            if first < 0 and bad[b] != 0.0:
                first = e0 + b
    return first


@nb.njit(cache=True, error_model="numpy")
def equilibrium_lce_batch(X, U, P, lo0, hi0, niter, LCE):
    """Normalised CE lengths LCE (n, 16) at which every muscle of the states X (n, 50) is isometric (its Lce rows
    are ignored), with excitations U (n, 16): bisection of dLce/dt = 0 on [lo0, hi0] (``niter`` halvings; dLce/dt
    decreases through zero as Lce grows). In blocks of LANES states, evaluating only the muscles."""
    n = X.shape[0]
    xb, ub, mb, ob, jdb, ws, bad = _block_scratch()
    lo = np.empty((16, LANES))
    hi = np.empty((16, LANES))
    for e0 in range(0, n, LANES):
        nl = min(LANES, n - e0)
        _load_block(X, U, U, False, e0, nl, xb, ub, mb)
        for i in range(16):
            for b in range(nl):
                lo[i, b] = lo0
                hi[i, b] = hi0
        for _ in range(niter):
            for i in range(16):
                for b in range(nl):
                    xb[18 + i, b] = 0.5 * (lo[i, b] + hi[i, b])
            dyn_lanes(xb, ub, mb, False, P, ob, jdb, False, ws, bad, nl, False)
            for i in range(16):
                for b in range(nl):
                    mid = xb[18 + i, b]
                    up = ob[18 + i, b] > 0.0
                    lo[i, b] = mid if up else lo[i, b]
                    hi[i, b] = hi[i, b] if up else mid
        for b in range(nl):
            for i in range(16):
                LCE[e0 + b, i] = 0.5 * (lo[i, b] + hi[i, b])


# ---- fixed-step integrators -----------------------------------------------------------------------------------
ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
METHOD_ROS2 = 0
METHOD_RK4 = 1


@nb.njit(cache=True, error_model="numpy", inline="always")
def ros2_solve_lanes(R, Kk, JD, P, h, nl, ny):
    """Solve W k = r for rows ``0 .. ny-1`` (≥ 50: the body's, then any further explicit rows such as the closed
    loop's neurons) of ``nl`` lanes (r = R[:ny], k = Kk[:ny]), W = I - gamma h J_W.

    J_W is zero except in the 16 CE-length rows, where it holds each muscle's own scalar derivatives (JD, from the
    model evaluation): d(Lcedot)/dLce (its stabilising, negative part) and d(Lcedot)/dLm times dLm/dq (the
    path-length coupling that makes the fast CE mode follow the moving joints). The other rows stay explicit
    (k = r). W is block-triangular, so the solve is a division per muscle. Any W keeps ROS2 second-order.
    """
    for i in range(18):
        for b0 in range(nl):
            b = nb.uint64(b0)
            Kk[i, b] = R[i, b]
    for i in range(34, ny):
        for b0 in range(nl):
            b = nb.uint64(b0)
            Kk[i, b] = R[i, b]
    gh = ROS2_GAMMA * h
    for i in range(16):
        base = OFF_MUS + i * NMCOL + M_D
        j0 = 0 if i < 8 else 3
        d0 = P[base + j0]
        d1 = P[base + j0 + 1]
        d2 = P[base + j0 + 2]
        for b0 in range(nl):
            b = nb.uint64(b0)
            lm_rate = ((0.0 - d0 * Kk[3 + j0, b]) - d1 * Kk[4 + j0, b]) - d2 * Kk[5 + j0, b]
            Kk[18 + i, b] = (R[18 + i, b] + gh * JD[16 + i, b] * lm_rate) / (1.0 - gh * min(JD[i, b], 0.0))


@nb.njit(cache=True, error_model="numpy")
def _ros2_body_step(X, UT, iu0, iu1, MT, im, has_M, P, h, OUT, JD, K1, Y2, R, ub, mb, ws, bad):
    """One ROS2 step (Verwer, Spee, Blom & Hundsdorfer 1999) of the body alone, one lane; X (50, 1) is updated
    in place. The inputs are rows iu0, iu1 of UT and im of MT. Returns 0, or 1 on a non-finite input."""
    for i in range(16):
        ub[i, 0] = UT[iu0, i]
    if has_M:
        for i in range(9):
            mb[i, 0] = MT[im, i]
    dyn_lane1(X, ub, mb, has_M, P, OUT, JD, True, ws, bad)
    if bad[0] != 0.0:
        return 1
    ros2_solve_lanes(OUT, K1, JD, P, h, 1, 50)
    for i in range(50):
        Y2[i, 0] = X[i, 0] + h * K1[i, 0]
    for i in range(16):
        ub[i, 0] = UT[iu1, i]
    dyn_lane1(Y2, ub, mb, has_M, P, OUT, JD, False, ws, bad)
    if bad[0] != 0.0:
        return 1
    for i in range(50):
        R[i, 0] = OUT[i, 0] - 2.0 * K1[i, 0]
    ros2_solve_lanes(R, Y2, JD, P, h, 1, 50)  # Y2 now holds k2
    for i in range(50):
        X[i, 0] += h * (1.5 * K1[i, 0] + 0.5 * Y2[i, 0])
    return 0


@nb.njit(cache=True, error_model="numpy")
def _rk4_body_step(X, UT, n, MT, im, has_M, P, h, OUT, JD, Kk, Y, ub, mb, ws, bad):
    """One classical RK4 step of the body alone (inputs: rows 2n, 2n+1, 2n+2 of UT); X (50, 1) in place."""
    for i in range(50):
        Y[i, 0] = X[i, 0]
    if has_M:
        for i in range(9):
            mb[i, 0] = MT[im, i]
    for stage in range(4):
        iu = 2 * n if stage == 0 else (2 * n + 2 if stage == 3 else 2 * n + 1)
        for i in range(16):
            ub[i, 0] = UT[iu, i]
        dyn_lane1(Y, ub, mb, has_M, P, OUT, JD, False, ws, bad)
        if bad[0] != 0.0:
            return 1
        wgt = 1.0 if (stage == 0 or stage == 3) else 2.0
        frac = 0.5 if stage < 2 else 1.0
        for i in range(50):
            Kk[i, 0] += wgt * OUT[i, 0]
            if stage < 3:
                Y[i, 0] = X[i, 0] + frac * h * OUT[i, 0]
    for i in range(50):
        X[i, 0] += h / 6.0 * Kk[i, 0]
        Kk[i, 0] = 0.0
    return 0


@nb.njit(cache=True, error_model="numpy")
def simulate_body(x, UT, MT, has_M, P, h, nsteps, nsub, method, XS, s0):
    """Integrate ``nsteps`` steps from x (in place, C-contiguous), storing every ``nsub``-th state into XS[s0 + ...].

    UT/MT hold the inputs at the step boundaries (ROS2: rows n, n+1) or half steps (RK4: rows 2n, 2n+1, 2n+2).
    Returns -1, or the index of the step at which the state became non-finite (x then holds the last finite
    state).
    """
    X = x.reshape((50, 1))
    out = np.empty((NOUT, 1))
    jd = np.empty((32, 1))
    a = np.zeros((50, 1))
    b = np.zeros((50, 1))
    c = np.zeros((50, 1))
    ub = np.empty((16, 1))
    mb = np.zeros((9, 1))
    ws = np.empty((NWORK, 1))
    bad = np.empty(1)
    xprev = np.empty(50)
    for n in range(nsteps):
        for i in range(50):
            xprev[i] = X[i, 0]
        if method == METHOD_ROS2:
            st = _ros2_body_step(X, UT, n, n + 1, MT, n if has_M else 0, has_M, P, h, out, jd, a, b, c, ub, mb, ws, bad)
        else:
            st = _rk4_body_step(X, UT, n, MT, 2 * n if has_M else 0, has_M, P, h, out, jd, a, b, ub, mb, ws, bad)
        finite = True
        for i in range(50):
            if not math.isfinite(X[i, 0]):
                finite = False
        if st != 0 or not finite:
            for i in range(50):
                X[i, 0] = xprev[i]
            return n
        if (n + 1) % nsub == 0:
            k = s0 + (n + 1) // nsub
            for i in range(50):
                XS[k, i] = X[i, 0]
    return -1
