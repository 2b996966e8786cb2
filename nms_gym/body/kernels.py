"""Compiled gait2de kernels (numba): one implementation of the model, written over lanes, and its ROS2 stage.

The states of a block are the columns ("lanes") of 2-D arrays (one row per state entry, :mod:`nms_gym.body.layout`),
and every stage of the model is a loop over the lanes, which LLVM vectorises. The equations themselves are the
scalar functions of :mod:`nms_gym.body.physics` (muscles, passive joints, contact), inlined into the lane loops;
the multibody part (kinematics, point Jacobians, mass matrix, Cholesky solve) is a stage function each.
:func:`eval_lanes` compiles the model for a run-time lane count (blocks of :data:`LANES` states), :func:`eval_lane1`
for one lane (scalar code); :func:`dyn_one`, :func:`dyn_batch`, :func:`simulate_body` and, through the body interface
(:mod:`nms_gym.body.interface`), the closed loop and the tasks call those two, each compiled once. Parameters
arrive as the flat vector built by :meth:`Gait2deParams.pack` (index constants in :mod:`nms_gym.body.params`).

Output block layout (``NOUT`` rows): xdot [``O_XDOT`` : +50], grf [``O_GRF`` : +6], stick [``O_STICK`` : +20],
muscle forces [``O_FORCE`` : +16] (N), joint moments [``O_MOM`` : +6] (N m). An evaluation with ``want_jd`` also
writes the data from which the ROS2 stage (:func:`ros2_stage_lanes`) builds its W (layout ``JD_*``): every muscle's
CE-velocity derivatives and, for a free body in ground contact, the mass matrix and the ground-friction damping
matrix D_f (:func:`w_solve_lanes`; the method and its measured accuracy: :mod:`nms_gym.body.integrate`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from .._vmath import lane, vsincos
from . import interface
from .aid import A_LEVEL, aid_trunk_loads
from .layout import ACT, LCE, NDOF, NJOINTS, NMUS, NSTATES, NSTICK, QDOT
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
    S_AID,
    S_B,
    S_CC,
    S_CE_W,
    S_CK,
    S_CLIN,
    S_CONTACT,
    S_DAMP,
    S_FIXED,
    S_G,
    S_GMAX,
    S_INER,
    S_K1,
    S_K2,
    S_KCOMP,
    S_KPEE,
    S_LCMIN,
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
from .physics import (
    activation_rate,
    ce_velocity,
    contact_friction_damping,
    contact_point_force,
    force_length,
    hill_constants,
    max_shortening_velocity,
    muscle_path_length,
    passive_joint_moment,
    pee_force,
    see_force,
)

_Q0, _QD0, _LCE0, _ACT0 = 0, QDOT.start, LCE.start, ACT.start  # first rows of q, qdot, Lce, a in the state block
NTRUNK = 3  # hip x, hip y, trunk angle: the DOFs a held trunk removes
MUSCLES_PER_LEG = NMUS // 2  # muscles 0..7 act on the right leg's joints 0..2, muscles 8..15 on the left's 3..5

# Output block layout
O_XDOT = 0
O_GRF = O_XDOT + NSTATES
O_STICK = O_GRF + 6
O_FORCE = O_STICK + 2 * NSTICK
O_MOM = O_FORCE + NMUS
NOUT = O_MOM + NJOINTS

# The input domain of the one-state and batched API (Gait2de.dynamics): excitations in [U_MIN, U_MAX] — the range
# over which the model is verified against the original (its reference walking solution, result21, uses
# excitations up to 2; the closed loop clips its motoneuron excitations to [0, 1]) — and positive CE lengths.
U_MIN, U_MAX = 0.0, 2.0
# the codes dyn_one and dyn_batch return
OK, NONFINITE_INPUT, OUT_OF_DOMAIN, NONFINITE_OUTPUT = 0, 1, 2, 3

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
        kept = [j for j in row if j >= NTRUNK]
        out[r, : len(kept)] = kept
    return out


# The same tables for the held trunk, where only the six joint DOFs move (segment angles still use CHAIN).
CHAIN_H = _joint_only(CHAIN)
PT_DOFS_H = _joint_only(PT_DOFS)
PT_NDOF_H = (PT_DOFS_H >= 0).sum(axis=1).astype(np.int64)
CONTACT_POINTS = np.array([0, 7, 8, 9, 12, 13, 10, 11, 14, 15], dtype=np.int64)  # safety points, then heel/toe
N_SAFETY_POINTS = 6  # trunk CM, hip, knees, ankles: keep a fallen body out of the floor, not part of the GRF
STICK_POINTS = np.array([0, 7, 8, 9, 10, 11, 12, 13, 14, 15], dtype=np.int64)
PT_VEL = np.isin(np.arange(NPOINTS), CONTACT_POINTS)  # points whose velocity is needed (contact friction, damping)
PT_ACC = np.arange(NPOINTS) < NSEG  # points whose Jdot qdot is needed (the body centres of mass)


def _jacobian_rows() -> tuple[np.ndarray, int]:
    """Row of the x component of d(point p)/d(q_j) in the work block (the y component is the next row), -1 where
    point p does not depend on q_j; and the number of rows. Only the non-zero columns are stored."""
    rows = np.full((NPOINTS, NDOF), -1, dtype=np.int64)
    r = 0
    for p in range(NPOINTS):
        for c in range(PT_NDOF[p]):
            rows[p, PT_DOFS[p, c]] = r
            r += 2
    return rows, r


# Work block layout (rows of a (NWORK, lanes) array; each row holds one quantity for every lane). The kernel
# addresses its arrays by row and lane only: array views cost a reference-counted allocation each in numba.
W_Q = 0  # (9) q, the held values in the trunk rows of a held trunk
W_QD = W_Q + NDOF  # (9) qdot (0 in the trunk rows of a held trunk)
W_MOM = W_QD + NDOF  # (6) joint moments
W_CS = W_MOM + NJOINTS  # (7) cos of the segment angles
W_SN = W_CS + NSEG  # (7) sin of the segment angles
W_DPHI = W_SN + NSEG  # (7) segment angular velocities
W_PH = W_DPHI + NSEG  # (7) segment angles
W_RX, W_RY, W_FX, W_FY = W_PH + NSEG, W_PH + NSEG + 1, W_PH + NSEG + 2, W_PH + NSEG + 3  # temporaries
W_POS = W_FY + 1  # (16 points, x y)
W_VEL = W_POS + 2 * NPOINTS
W_ACC = W_VEL + 2 * NPOINTS  # Jdot qdot
W_GQ = W_ACC + 2 * NPOINTS  # (9) generalised forces
W_A = W_GQ + NDOF  # (n, n) mass matrix, then its Cholesky factor
W_Z = W_A + NDOF * NDOF  # (n) accelerations
_JROWS, _NJ = _jacobian_rows()
W_J = W_Z + NDOF
JROW = _JROWS + W_J  # the point Jacobians' rows
W_DF = W_J + _NJ  # (10, in CONTACT_POINTS order) friction dampings -Fx/xdot (N s/m), written for the W data only
NWORK = W_DF + CONTACT_POINTS.shape[0]
LANES = 64  # states per block in the batched kernels (a work block is then NWORK * 64 * 8 bytes)

# Layout of the Jacobian data JD (rows of a (NJD, lanes) array) that an evaluation with ``want_jd`` gives the ROS2
# stage, from which the stage builds W (:func:`w_solve_lanes`). Symmetric 9 x 9 matrices are stored as their lower
# triangle packed by rows: entry (r, c) at TRI[r, c] = R (R + 1)/2 + C, R = max(r, c), C = min(r, c).
NTRI = NDOF * (NDOF + 1) // 2  # 45
JD_DLCE = 0  # (16) d(Lcedot_i)/dLce_i (1/s)
JD_DLM = JD_DLCE + NMUS  # (16) d(Lcedot_i)/dLm_i (1/(m s))
JD_M = JD_DLM + NMUS  # (45, packed) the mass matrix M (free body in contact only); the stage factorises A there
JD_DF = JD_M + NTRI  # (45, packed) D_f = Σ_p d_p j_pᵀ j_p, the ground-friction damping matrix (free body in contact)
NJD = JD_DF + NTRI
TRI = np.array([[(max(r, c) * (max(r, c) + 1)) // 2 + min(r, c) for c in range(NDOF)] for r in range(NDOF)],
               dtype=np.int64)  # fmt: skip


# ---- the model, stage by stage -------------------------------------------------------------------------------------
_STAGE = {"cache": True, "error_model": "numpy"}
# the free body in contact's W work, called (not inlined): the held-trunk and no-ground code stays as before ROS2-F
_CALLED = {"cache": True, "error_model": "numpy"}


@nb.njit(**_STAGE)
def friction_in_w(P):
    """Whether the integrator's W holds the ground friction (:func:`w_solve_lanes`): a free trunk with ground
    contact. A held trunk or a body without ground keeps the CE-only W, bit for bit (and so does a free body whose
    packed parameters set ``S_CE_W``: the W before ROS2-F, for comparisons)."""
    return P[S_FIXED] == 0.0 and P[S_CONTACT] != 0.0 and P[S_CE_W] == 0.0


@nb.njit(**_STAGE)
def _inputs_lanes(X, U, MM, has_M, P, WS, BAD, nl):
    """BAD = 0 where the lane's inputs are finite, NaN where not; the work block's q and qdot (the held values in the
    trunk rows of a held trunk)."""
    fixed = P[S_FIXED] != 0.0
    for b0 in range(nl):
        BAD[lane(b0)] = 0.0
    for i in range(NSTATES):
        for b0 in range(nl):
            b = lane(b0)
            BAD[b] += X[i, b] * 0.0  # 0 for a finite entry, NaN for inf or NaN
    for i in range(NMUS):
        for b0 in range(nl):
            b = lane(b0)
            BAD[b] += U[i, b] * 0.0
    if has_M:
        for i in range(NDOF):
            for b0 in range(nl):
                b = lane(b0)
                BAD[b] += MM[i, b] * 0.0
    for i in range(NDOF):
        held = fixed and i < NTRUNK
        pt = P[S_TRUNK + i] if held else 0.0
        for b0 in range(nl):
            b = lane(b0)
            WS[W_Q + i, b] = pt if held else X[_Q0 + i, b]
            WS[W_QD + i, b] = 0.0 if held else X[_QD0 + i, b]


@nb.njit(**_STAGE)
def _passive_moments_lanes(MM, has_M, P, WS, nl):
    """WS[W_MOM + j] = the passive moment of joint DOF j (:func:`~nms_gym.body.physics.passive_joint_moment`), which
    starts from the extra joint moment M[3 + j] when loads are given."""
    k1 = P[S_K1]
    k2 = P[S_K2]
    bj = P[S_B]
    for j in range(NJOINTS):
        qmin = P[S_QMIN + j]
        qmax = P[S_QMAX + j]
        for b0 in range(nl):
            b = lane(b0)
            m_extra = MM[NTRUNK + j, b] if has_M else 0.0
            WS[W_MOM + j, b] = passive_joint_moment(WS[W_Q + NTRUNK + j, b], WS[W_QD + NTRUNK + j, b], m_extra, qmin,
                                                    qmax, k1, k2, bj)  # fmt: skip


@nb.njit(**_STAGE)
def _muscle_lanes(X, U, P, OUT, JD, want_jd, WS, nl):
    """The 16 Hill muscles of ``nl`` lanes: SEE forces (OUT, N), their joint moments (added to WS[W_MOM]), CE
    velocities and activation rates (OUT) and, if ``want_jd``, the CE-velocity Jacobians (JD):
    JD[JD_DLCE + i] = d(Lcedot_i)/dLce_i (1/s), JD[JD_DLM + i] = d(Lcedot_i)/dLm_i (1/(m s))."""
    # every divisor that is the same for all lanes is inverted here, outside the lane loops
    i_tact = 1.0 / P[S_TACT]
    i_tdeact = 1.0 / P[S_TDEACT]
    vk = P[S_VK]
    ek = math.exp(-vk)
    hc = hill_constants(P[S_A], P[S_GMAX], P[S_DAMP])
    i_w = 1.0 / P[S_W]
    kpee = P[S_KPEE]
    lcmin = P[S_LCMIN]  # the compressive element (0: off, and every Lce in the domain is above it)
    kcomp = P[S_KCOMP]
    vmax0 = P[S_VMAX]
    for i in range(NMUS):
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
        j0 = 0 if i < MUSCLES_PER_LEG else 3  # the leg's hip, knee, ankle
        d0 = P[r + M_D + j0]
        d1 = P[r + M_D + j0 + 1]
        d2 = P[r + M_D + j0 + 2]
        for b0 in range(nl):
            b = lane(b0)
            lm = muscle_path_length(l0, d0, d1, d2, WS[W_Q + NTRUNK + j0, b], WS[W_Q + NTRUNK + 1 + j0, b],
                                    WS[W_Q + NTRUNK + 2 + j0, b])  # fmt: skip
            lce = X[_LCE0 + i, b]
            a = X[_ACT0 + i, b]
            fsee, dfsee = see_force(lm - lce * lceopt - seeslack, see_lin, ksee, lceopt)
            fpee, dfpee = pee_force(lce - peeslack, pee_lin, kpee)
            fiso, dfiso = force_length(lce, i_w)
            vmax = max_shortening_velocity(a, vmax0, vk, ek)
            dc = lcmin - lce
            short = dc > 0.0
            fce = (fsee - fpee + kcomp * dc * dc) if short else (fsee - fpee)
            v, dv_dfce, dv_fiso = ce_velocity(fce, a, fiso, dfiso, vmax, hc)
            force = fsee * fmax
            OUT[O_FORCE + i, b] = force
            WS[W_MOM + j0, b] += d0 * force
            WS[W_MOM + j0 + 1, b] += d1 * force
            WS[W_MOM + j0 + 2, b] += d2 * force
            OUT[O_XDOT + _LCE0 + i, b] = v
            if want_jd:
                dfce = (dfsee - dfpee - 2.0 * kcomp * dc) if short else (dfsee - dfpee)
                JD[JD_DLCE + i, b] = dv_dfce * dfce + dv_fiso
                JD[JD_DLM + i, b] = dv_dfce * (-dfsee * i_lceopt)  # dF_SEE/dLm = -dF_SEE/dLce / Lceopt
            OUT[O_XDOT + _ACT0 + i, b] = activation_rate(U[i, b], a, i_tact, i_tdeact)


@nb.njit(**_STAGE)
def _kinematics_lanes(P, OUT, WS, nl):
    """Segment angles and their sines and cosines; every point's position (and, where read, velocity and
    Jdot·qdot) and the non-zero columns of its Jacobian; the stick-figure output.

    A point is r = H + Σ_k (a_k e1(φ_k) + b_k e2(φ_k)) over the segment angles φ_k of its chain, e1 = (cos, sin),
    e2 = (−sin, cos): ∂r/∂q_j = Σ_k (a_k e2 − b_k e1) ∂φ_k/∂q_j, and Jdot·qdot = −Σ_k (a_k e1 + b_k e2) φ̇_k²."""
    fixed = P[S_FIXED] != 0.0
    for k in range(NSEG):
        for b0 in range(nl):
            b = lane(b0)
            WS[W_PH + k, b] = 0.0
            WS[W_DPHI + k, b] = 0.0
        for cc in range(4):
            j = CHAIN[k, cc]
            if j < 0:
                break
            for b0 in range(nl):
                b = lane(b0)
                WS[W_PH + k, b] += WS[W_Q + j, b]
                WS[W_DPHI + k, b] += WS[W_QD + j, b]
        for b0 in range(nl):
            b = lane(b0)
            WS[W_SN + k, b], WS[W_CS + k, b] = vsincos(WS[W_PH + k, b])
    chain = CHAIN_H if fixed else CHAIN  # the DOFs (rows of M and Q) each segment angle moves
    pdofs = PT_DOFS_H if fixed else PT_DOFS
    pndof = PT_NDOF_H if fixed else PT_NDOF
    for p in range(NPOINTS):
        rp = W_POS + 2 * p
        rv = W_VEL + 2 * p
        ra = W_ACC + 2 * p
        for b0 in range(nl):
            b = lane(b0)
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
                b = lane(b0)
                WS[jx, b] = 1.0 if j == 0 else 0.0  # d(x)/d(hip x) = 1
                WS[jx + 1, b] = 1.0 if j == 1 else 0.0  # d(y)/d(hip y) = 1
        for ks in range(3):
            k = PT_SEGS[p, ks]
            if k < 0:
                break
            pa = P[OFF_PA + p * NSEG + k]
            pb = P[OFF_PB + p * NSEG + k]
            for b0 in range(nl):
                b = lane(b0)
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
                    b = lane(b0)
                    dp = WS[W_DPHI + k, b]
                    WS[rv, b] -= WS[W_RY, b] * dp
                    WS[rv + 1, b] += WS[W_RX, b] * dp
            if PT_ACC[p]:
                for b0 in range(nl):
                    b = lane(b0)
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
                    b = lane(b0)
                    WS[jx, b] -= WS[W_RY, b]
                    WS[jx + 1, b] += WS[W_RX, b]
    for i in range(NSTICK):
        rp = W_POS + 2 * STICK_POINTS[i]
        for b0 in range(nl):
            b = lane(b0)
            OUT[O_STICK + 2 * i, b] = WS[rp, b]
            OUT[O_STICK + 2 * i + 1, b] = WS[rp + 1, b]


@nb.njit(**_STAGE)
def _add_point_force(p, pdofs, pndof, WS, nl):
    """Q += J_pᵀ (F_x, F_y) for the force in WS[W_FX], WS[W_FY] at point p."""
    for c in range(pndof[p]):
        j = pdofs[p, c]
        jx = JROW[p, j]
        for b0 in range(nl):
            b = lane(b0)
            WS[W_GQ + j, b] += WS[jx, b] * WS[W_FX, b] + WS[jx + 1, b] * WS[W_FY, b]


@nb.njit(**_STAGE)
def _generalised_forces_lanes(MM, has_M, AG, P, OUT, WS, nl):
    """Q = Σ_i J_iᵀ(−m_i g ŷ − m_i Jdot_i qdot) + Σ_p J_pᵀ F_p + J_trunkᵀ (M1, M2) + (0, 0, M3, joint moments)
    + Q_aid, F_p the contact forces (:func:`~nms_gym.body.physics.contact_point_force`), Q_aid the equilibrium aid's
    generalised forces (:func:`~nms_gym.body.aid.aid_trunk_loads`, free trunk with a non-zero aid level only),
    multiplied by each lane's aid gain ``AG[b]`` (1 = the packed level as it is); and the GRF output (heel and toe
    points only, Mz about the origin)."""
    fixed = P[S_FIXED] != 0.0
    pdofs = PT_DOFS_H if fixed else PT_DOFS
    pndof = PT_NDOF_H if fixed else PT_NDOF
    for j in range(NDOF):
        for b0 in range(nl):
            WS[W_GQ + j, lane(b0)] = 0.0
    g = P[S_G]
    for i in range(NSEG):  # gravity and velocity-product terms of each body CM (points 0..6)
        m = P[S_MASS + i]
        ra = W_ACC + 2 * i
        for b0 in range(nl):
            b = lane(b0)
            WS[W_FX, b] = -m * WS[ra, b]
            WS[W_FY, b] = -m * g - m * WS[ra + 1, b]
        _add_point_force(i, pdofs, pndof, WS, nl)
    for k in range(6):
        for b0 in range(nl):
            OUT[O_GRF + k, lane(b0)] = 0.0
    n_contact = CONTACT_POINTS.shape[0] if P[S_CONTACT] != 0.0 else 0  # (no ground: no contact forces, GRF 0)
    ck = P[S_CK]
    cc_ = P[S_CC]
    clin = P[S_CLIN]
    mu = P[S_MU]
    v0 = P[S_V0]
    for ci in range(n_contact):
        p = CONTACT_POINTS[ci]
        rp = W_POS + 2 * p
        rv = W_VEL + 2 * p
        for b0 in range(nl):
            b = lane(b0)
            WS[W_FX, b], WS[W_FY, b] = contact_point_force(WS[rp + 1, b], WS[rv, b], WS[rv + 1, b], ck, cc_, clin,
                                                           mu, v0)  # fmt: skip
        _add_point_force(p, pdofs, pndof, WS, nl)
        if ci >= N_SAFETY_POINTS:  # heel and toe: R foot first, then L
            o = O_GRF + (0 if ci < N_SAFETY_POINTS + 2 else 3)
            for b0 in range(nl):
                b = lane(b0)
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
                b = lane(b0)
                WS[W_GQ + j, b] += WS[jx, b] * MM[0, b] + WS[jx + 1, b] * MM[1, b]
        for b0 in range(nl):
            b = lane(b0)
            WS[W_GQ + 2, b] += MM[2, b]
    if P[S_AID + A_LEVEL] != 0.0 and not fixed:  # the equilibrium aid (nms_gym.body.aid): a force at the hip
        # point and a moment on the trunk, i.e. generalised forces on q0..q2 directly; level 0 = skipped, bit for bit
        for b0 in range(nl):
            b = lane(b0)
            fx, fy, mz = aid_trunk_loads(WS[W_Q + 1, b], WS[W_Q + 2, b], WS[W_QD, b], WS[W_QD + 1, b], WS[W_QD + 2, b],
                                         P, S_AID)  # fmt: skip
            gain = AG[b]
            WS[W_GQ, b] += fx * gain
            WS[W_GQ + 1, b] += fy * gain
            WS[W_GQ + 2, b] += mz * gain
    for j in range(NJOINTS):
        for b0 in range(nl):
            b = lane(b0)
            WS[W_GQ + NTRUNK + j, b] += WS[W_MOM + j, b]


@nb.njit(**_STAGE)
def _mass_matrix_lanes(P, WS, nl):
    """M = Σ_i m_i J_iᵀ J_i + I_i s_i s_iᵀ (lower triangle, in WS[W_A]) over the moving DOFs (n = 9, or 6 for a
    held trunk): J_i the CM Jacobian, s_i the DOFs whose sum is segment i's angle."""
    fixed = P[S_FIXED] != 0.0
    chain = CHAIN_H if fixed else CHAIN
    pdofs = PT_DOFS_H if fixed else PT_DOFS
    pndof = PT_NDOF_H if fixed else PT_NDOF
    j0 = NTRUNK if fixed else 0
    n = NDOF - j0
    for i in range(n * n):
        for b0 in range(nl):
            WS[W_A + i, lane(b0)] = 0.0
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
                    b = lane(b0)
                    WS[ar, b] += m * (WS[jxr, b] * WS[jxc, b] + WS[jxr + 1, b] * WS[jxc + 1, b])
        for c1 in range(4):  # rotational inertia: s_i s_i^T over the chain of body i
            jr = chain[i, c1]
            if jr < 0:
                break
            for c2 in range(c1 + 1):  # chains are ascending: jc <= jr
                ar = W_A + n * (jr - j0) + chain[i, c2] - j0
                for b0 in range(nl):
                    WS[ar, lane(b0)] += inertia


@nb.njit(**_CALLED)
def _friction_w_data_lanes(P, JD, WS, nl):
    """The free body's W data (JD layout above): M (the assembled mass matrix, before its factorisation) into
    JD[JD_M], and the ground-friction damping matrix D_f = Σ_p d_p j_pᵀ j_p into JD[JD_DF], over the 10 contact
    points p (d_p their friction dampings, :func:`~nms_gym.body.physics.contact_friction_damping`, into WS[W_DF + p];
    j_p the ground-x row of their Jacobian). Called after the mass matrix, before its factorisation."""
    ck = P[S_CK]
    cc_ = P[S_CC]
    clin = P[S_CLIN]
    mu = P[S_MU]
    v0 = P[S_V0]
    for ci in range(CONTACT_POINTS.shape[0]):
        p = CONTACT_POINTS[ci]
        rp = W_POS + 2 * p
        rv = W_VEL + 2 * p
        for b0 in range(nl):
            b = lane(b0)
            WS[W_DF + ci, b] = contact_friction_damping(WS[rp + 1, b], WS[rv, b], WS[rv + 1, b], ck, cc_, clin, mu, v0)
    for r in range(NDOF):
        for c in range(r + 1):
            t = TRI[r, c]
            ar = W_A + NDOF * r + c
            for b0 in range(nl):
                b = lane(b0)
                JD[JD_M + t, b] = WS[ar, b]
                JD[JD_DF + t, b] = 0.0
    for ci in range(CONTACT_POINTS.shape[0]):
        p = CONTACT_POINTS[ci]
        for r in range(PT_NDOF[p]):
            jr = PT_DOFS[p, r]
            jxr = JROW[p, jr]
            for c in range(r + 1):  # a point's DOF list is ascending: jc <= jr
                jc = PT_DOFS[p, c]
                jxc = JROW[p, jc]
                t = JD_DF + TRI[jr, jc]
                for b0 in range(nl):
                    b = lane(b0)
                    JD[t, b] += WS[W_DF + ci, b] * (WS[jxr, b] * WS[jxc, b])


@nb.njit(**_STAGE)
def _solve_accelerations_lanes(P, OUT, WS, nl):
    """qddot = M⁻¹ Q: Cholesky factorisation (lower, in place, keeping the reciprocals of the diagonal), forward and
    back substitution; xdot's q rows = qdot, its qdot rows = qddot (0 in the trunk rows of a held trunk)."""
    fixed = P[S_FIXED] != 0.0
    j0 = NTRUNK if fixed else 0
    n = NDOF - j0
    for c in range(n):
        rc = W_A + n * c
        for k in range(c):
            for b0 in range(nl):
                b = lane(b0)
                WS[rc + c, b] -= WS[rc + k, b] * WS[rc + k, b]
        for b0 in range(nl):
            b = lane(b0)
            WS[rc + c, b] = 1.0 / math.sqrt(WS[rc + c, b])
        for r in range(c + 1, n):
            rr = W_A + n * r
            for k in range(c):
                for b0 in range(nl):
                    b = lane(b0)
                    WS[rr + c, b] -= WS[rr + k, b] * WS[rc + k, b]
            for b0 in range(nl):
                b = lane(b0)
                WS[rr + c, b] *= WS[rc + c, b]
    for r in range(n):
        rr = W_A + n * r
        for b0 in range(nl):
            b = lane(b0)
            WS[W_Z + r, b] = WS[W_GQ + j0 + r, b]
        for k in range(r):
            for b0 in range(nl):
                b = lane(b0)
                WS[W_Z + r, b] -= WS[rr + k, b] * WS[W_Z + k, b]
        for b0 in range(nl):
            b = lane(b0)
            WS[W_Z + r, b] *= WS[rr + r, b]
    for r in range(n - 1, -1, -1):
        for k in range(r + 1, n):
            ak = W_A + n * k + r
            for b0 in range(nl):
                b = lane(b0)
                WS[W_Z + r, b] -= WS[ak, b] * WS[W_Z + k, b]
        for b0 in range(nl):
            b = lane(b0)
            WS[W_Z + r, b] *= WS[W_A + n * r + r, b]
    for j in range(NDOF):
        for b0 in range(nl):
            b = lane(b0)
            OUT[O_XDOT + _Q0 + j, b] = WS[W_QD + j, b]
            OUT[O_XDOT + _QD0 + j, b] = 0.0 if j < j0 else WS[W_Z + j - j0, b]


@nb.njit(**_STAGE)
def _dyn_lanes_impl(X, U, MM, has_M, AG, P, OUT, JD, want_jd, WS, BAD, nl, full):
    """gait2de at the ``nl`` states in columns ``0 .. nl-1`` ("lanes") of the blocks: X (≥50, ·) states,
    U (16, ·) excitations, MM (9, ·) loads (read only if ``has_M``), AG (·) each lane's gain on the equilibrium
    aid's generalised forces (1: the packed aid level as it is; 0: no aid), OUT (NOUT, ·) outputs, JD (NJD, ·) the
    data of the integrator's W (if ``want_jd``; layout ``JD_*``), WS (NWORK, ·) work block, BAD (·): 0 where the
    lane's inputs are finite, NaN where not (the lane's outputs are then meaningless). ``full`` False: only the muscle
    outputs (SEE forces, CE velocities, activation rates) and the joint moments are written (the rest of OUT is left
    as it was).

    Evaluation order as the original: inputs → passive joint moments → muscles (adding their moments) → kinematics →
    generalised forces (gravity, velocity products, contact, loads, joint moments) → mass matrix (and, for the W data
    of a free body in contact, its copy and D_f) → accelerations.
    """
    _inputs_lanes(X, U, MM, has_M, P, WS, BAD, nl)
    _passive_moments_lanes(MM, has_M, P, WS, nl)
    _muscle_lanes(X, U, P, OUT, JD, want_jd, WS, nl)
    for j in range(NJOINTS):
        for b0 in range(nl):
            b = lane(b0)
            OUT[O_MOM + j, b] = WS[W_MOM + j, b]
    if not full:  # the muscle outputs only (SEE forces, CE velocities, activation rates, joint moments)
        return
    _kinematics_lanes(P, OUT, WS, nl)
    _generalised_forces_lanes(MM, has_M, AG, P, OUT, WS, nl)
    _mass_matrix_lanes(P, WS, nl)
    if want_jd and friction_in_w(P):  # the W data of the free body in contact: M and D_f
        _friction_w_data_lanes(P, JD, WS, nl)
    _solve_accelerations_lanes(P, OUT, WS, nl)


# The batched kernels call the implementation with a run-time lane count (blocks of LANES states: vector code);
# the one-state kernels call the same implementation with the constant 1, which LLVM turns into straight-line
# scalar code. Both compute every lane with the same IEEE operations in the same order (numba does not contract
# a*b+c into fused multiply-adds), so a state gives bit-identical results whichever way it is evaluated.
#
# The model is compiled exactly twice, as :func:`eval_lanes` and :func:`eval_lane1`: every caller, here and over
# the body interface, calls one of them (they are not inlined) with the same argument types — the flags passed
# through ``bool()`` and the lane count through ``int()``, so that numba never specialises them on a literal
# (each specialisation is a compile of the whole model, 10-20 s). A new call site must keep to the types in
# ``tests/test_first_use.py``, which checks that each has one compiled signature.
@nb.njit(cache=True, error_model="numpy")
def eval_lanes(X, U, MM, has_M, AG, P, OUT, JD, want_jd, WS, BAD, nl, full):
    """:func:`_dyn_lanes_impl` on ``nl`` lanes (vectorised): the body interface's ``eval_lanes``."""
    _dyn_lanes_impl(X, U, MM, has_M, AG, P, OUT, JD, want_jd, WS, BAD, nl, full)


@nb.njit(cache=True, error_model="numpy")
def eval_lane1(X, U, MM, has_M, AG, P, OUT, JD, want_jd, WS, BAD, nl, full):
    """:func:`_dyn_lanes_impl` on lane 0 only (scalar code; ``nl`` is ignored): the interface's ``eval_lane1``."""
    _dyn_lanes_impl(X, U, MM, has_M, AG, P, OUT, JD, want_jd, WS, BAD, 1, full)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _check_evaluation(X, U, OUT, BAD, b):
    """The code of lane ``b``'s evaluation: OK, NONFINITE_INPUT, OUT_OF_DOMAIN (an excitation outside
    [U_MIN, U_MAX] or a non-positive CE length) or NONFINITE_OUTPUT (finite inputs too extreme for the model)."""
    if BAD[b] != 0.0:
        return NONFINITE_INPUT
    for i in range(NMUS):
        if not (U_MIN <= U[i, b] <= U_MAX) or not X[_LCE0 + i, b] > 0.0:
            return OUT_OF_DOMAIN
    acc = 0.0
    for i in range(NOUT):
        acc += OUT[i, b] * 0.0
    return OK if acc == 0.0 else NONFINITE_OUTPUT


@nb.njit(cache=True, error_model="numpy", inline="always")
def _check_block(X, U, OUT, BAD, nl, acc):
    """:func:`_check_evaluation` of the first ``nl`` lanes of a block at once, in loops over lanes that LLVM
    vectorises (``acc``: LANES scratch): the first failing lane and its code, or (-1, OK)."""
    for b in range(nl):
        acc[b] = 0.0
    for i in range(NOUT):
        for b in range(nl):
            acc[b] += OUT[i, b] * 0.0  # NaN once any output is not finite
    for i in range(NMUS):
        for b in range(nl):
            inside = (U[i, b] >= U_MIN) & (U[i, b] <= U_MAX) & (X[_LCE0 + i, b] > 0.0)
            acc[b] += 0.0 if inside else 1.0
    for b in range(nl):
        if BAD[b] != 0.0 or acc[b] != 0.0:
            return b, _check_evaluation(X, U, OUT, BAD, b)
    return -1, OK


@nb.njit(cache=True, error_model="numpy")
def dyn_one(x, u, M, has_M, P, out, jd, want_jd):
    """Evaluate gait2de at one state. Writes ``out`` (NOUT) and, if ``want_jd``, the W data ``jd`` (NJD, layout
    ``JD_*``): the scalar Jacobians of each muscle's CE velocity, ``jd[JD_DLCE + i]`` = d(Lcedot_i)/dLce_i (1/s) and
    ``jd[JD_DLM + i]`` = d(Lcedot_i)/dLm_i (1/(m s)), and for a free body in contact M and D_f (packed).
    x, u, M and out must be C-contiguous (they are viewed as one-lane blocks).

    Returns OK (0), or NONFINITE_INPUT, OUT_OF_DOMAIN or NONFINITE_OUTPUT (:func:`_check_evaluation`).
    """
    jdb = np.empty((NJD, 1))
    bad = np.empty(1)
    X = x.reshape((NSTATES, 1))
    U = u.reshape((NMUS, 1))
    OUT = out.reshape((NOUT, 1))
    eval_lane1(X, U, M.reshape((NDOF, 1)), bool(has_M), np.ones(1), P, OUT, jdb, bool(want_jd), np.empty((NWORK, 1)),
               bad, 1, bool(True))  # fmt: skip  # noqa: UP018
    if want_jd:
        for i in range(NJD):
            jd[i] = jdb[i, 0]
    return _check_evaluation(X, U, OUT, bad, 0)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _block_scratch(width):
    """The blocks of one model evaluation on ``width`` lanes (LANES, or 1 for :func:`eval_lane1`): (X, U, M (zeros),
    OUT, JD, WS, BAD, the aid gains (ones))."""
    return (np.empty((NSTATES, width)), np.empty((NMUS, width)), np.zeros((NDOF, width)), np.empty((NOUT, width)),
            np.empty((NJD, width)), np.empty((NWORK, width)), np.empty(width), np.ones(width))  # fmt: skip


@nb.njit(cache=True, error_model="numpy", inline="always")
def _load_block(X, U, MM, has_M, e0, nl, xb, ub, mb):
    """Rows ``e0 .. e0+nl-1`` of X (n, 50), U (n, 16) and, if ``has_M``, MM (n, 9) into the columns of the blocks."""
    for b in range(nl):
        for i in range(NSTATES):
            xb[i, b] = X[e0 + b, i]
        for i in range(NMUS):
            ub[i, b] = U[e0 + b, i]
        if has_M:
            for i in range(NDOF):
                mb[i, b] = MM[e0 + b, i]


@nb.njit(cache=True, error_model="numpy")
def dyn_batch(X, U, MM, has_M, P, OUT):
    """gait2de at every row of X (n, 50), U (n, 16), MM (n, 9) (if ``has_M``) into OUT (n, NOUT), in blocks of
    LANES states. Returns (-1, OK), or the first row whose evaluation failed and its code (:func:`_check_evaluation`;
    every row is evaluated)."""
    n = X.shape[0]
    xb, ub, mb, ob, jdb, ws, bad, gain = _block_scratch(LANES)
    acc = np.empty(LANES)
    first = -1
    code = OK
    for e0 in range(0, n, LANES):
        nl = min(LANES, n - e0)
        _load_block(X, U, MM, has_M, e0, nl, xb, ub, mb)
        eval_lanes(xb, ub, mb, bool(has_M), gain, P, ob, jdb, bool(False), ws, bad, int(nl), bool(True))  # noqa: UP018
        for b in range(nl):
            for i in range(NOUT):
                OUT[e0 + b, i] = ob[i, b]
        if first < 0:
            lane_bad, c = _check_block(xb, ub, ob, bad, nl, acc)
            if lane_bad >= 0:
                first = e0 + lane_bad
                code = c
    return first, code


@nb.njit(cache=True, error_model="numpy")
def equilibrium_lce_batch(X, U, P, lo0, hi0, niter, LCE_OUT):
    """Normalised CE lengths LCE_OUT (n, 16) at which every muscle of the states X (n, 50) is isometric (its Lce rows
    are ignored), with excitations U (n, 16): bisection of dLce/dt = 0 on [lo0, hi0] (``niter`` halvings; dLce/dt
    decreases through zero as Lce grows), one state at a time through :func:`eval_lane1` (muscles only): the
    one-state model that a single env's first reset compiles anyway (the lane version gives the same bits)."""
    n = X.shape[0]
    xb, ub, mb, ob, jdb, ws, bad, gain = _block_scratch(1)
    lo = np.empty(NMUS)
    hi = np.empty(NMUS)
    for e in range(n):
        for i in range(NSTATES):
            xb[i, 0] = X[e, i]
        for i in range(NMUS):
            ub[i, 0] = U[e, i]
            lo[i] = lo0
            hi[i] = hi0
        for _ in range(niter):
            for i in range(NMUS):
                xb[_LCE0 + i, 0] = 0.5 * (lo[i] + hi[i])
            eval_lane1(xb, ub, mb, bool(False), gain, P, ob, jdb, bool(False), ws, bad, 1, bool(False))  # noqa: UP018
            for i in range(NMUS):
                mid = xb[_LCE0 + i, 0]
                up = ob[O_XDOT + _LCE0 + i, 0] > 0.0
                lo[i] = mid if up else lo[i]
                hi[i] = hi[i] if up else mid
        for i in range(NMUS):
            LCE_OUT[e, i] = 0.5 * (lo[i] + hi[i])


# ---- ROS2: the one implementation of the integrator's stages ------------------------------------------------------
ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
METHOD_ROS2 = 0
METHOD_RK4 = 1


@nb.njit(cache=True, error_model="numpy", inline="always")
def w_solve_lanes(R, Kk, JD, P, h, nl, ny):
    """Solve W k = r for rows ``0 .. ny-1`` (≥ 50: the body's, then any further explicit rows such as the closed
    loop's neurons) of ``nl`` lanes (r = R[:ny], k = Kk[:ny]), W = I − γ h J_W, in every row but the speed rows of
    a free body in ground contact (those: :func:`_friction_rows_lanes`).

    J_W is zero except in the 16 CE-length rows, where it holds each muscle's own scalar derivatives (JD, from the
    model evaluation): d(Lcedot)/dLce (its stabilising, negative part) and d(Lcedot)/dLm times dLm/dq (the
    path-length coupling that makes the fast CE mode follow the moving joints), and, for a free body in ground
    contact (:func:`friction_in_w`), in the speed rows: −M⁻¹ D_f, the ground friction as a damper (D_f from the
    contact points' secant dampings; ∂(dv/dt)/∂v where they stick; :mod:`nms_gym.body.integrate`). The other rows
    stay explicit (k = r). W is block-triangular, so the solve is a division per muscle (and, in the speed rows,
    :func:`_friction_rows_lanes`). Any W keeps ROS2 second-order.
    """
    for i in range(_LCE0):
        for b0 in range(nl):
            b = lane(b0)
            Kk[i, b] = R[i, b]
    for i in range(_ACT0, ny):
        for b0 in range(nl):
            b = lane(b0)
            Kk[i, b] = R[i, b]
    gh = ROS2_GAMMA * h
    for i in range(NMUS):
        base = OFF_MUS + i * NMCOL + M_D
        j0 = 0 if i < MUSCLES_PER_LEG else 3
        d0 = P[base + j0]
        d1 = P[base + j0 + 1]
        d2 = P[base + j0 + 2]
        q0 = _Q0 + NTRUNK + j0  # the leg's hip row; the rates of q are k's q rows
        for b0 in range(nl):
            b = lane(b0)
            lm_rate = ((0.0 - d0 * Kk[q0, b]) - d1 * Kk[q0 + 1, b]) - d2 * Kk[q0 + 2, b]
            Kk[_LCE0 + i, b] = ((R[_LCE0 + i, b] + gh * JD[JD_DLM + i, b] * lm_rate)
                                / (1.0 - gh * min(JD[JD_DLCE + i, b], 0.0)))  # fmt: skip


@nb.njit(**_CALLED)
def _factor_friction_w_lanes(JD, gh, nl):
    """A = M + γh D_f in place of M (JD[JD_M]), then its Cholesky factor L (lower, packed, with the reciprocals of
    the diagonal, as :func:`_solve_accelerations_lanes` keeps M's). A is symmetric positive definite: M is, and
    D_f is positive semi-definite (every d_p ≥ 0)."""
    for t in range(NTRI):
        for b0 in range(nl):
            b = lane(b0)
            JD[JD_M + t, b] += gh * JD[JD_DF + t, b]
    for c in range(NDOF):
        cc = JD_M + TRI[c, c]
        for k in range(c):
            ck = JD_M + TRI[c, k]
            for b0 in range(nl):
                b = lane(b0)
                JD[cc, b] -= JD[ck, b] * JD[ck, b]
        for b0 in range(nl):
            b = lane(b0)
            JD[cc, b] = 1.0 / math.sqrt(JD[cc, b])
        for r in range(c + 1, NDOF):
            rc = JD_M + TRI[r, c]
            for k in range(c):
                for b0 in range(nl):
                    b = lane(b0)
                    JD[rc, b] -= JD[JD_M + TRI[r, k], b] * JD[JD_M + TRI[c, k], b]
            for b0 in range(nl):
                b = lane(b0)
                JD[rc, b] *= JD[cc, b]


@nb.njit(**_CALLED)
def _friction_rows_lanes(R, Kk, Z, JD, gh, nl):
    """The speed rows of W k = r for a free body in contact: (I + γh M⁻¹ D_f) k_v = r_v, i.e. A k_v = M r_v with
    A = M + γh D_f, solved as k_v = r_v − A⁻¹ (γh D_f r_v) with the factor of A (:func:`_factor_friction_w_lanes`;
    M itself is not needed). Reads r_v = R[9:18], subtracts from Kk[9:18] (which holds r_v, from
    :func:`w_solve_lanes`); Z (rows 0..8) is scratch and must not alias R's speed rows or Kk."""
    for r in range(NDOF):
        for b0 in range(nl):
            Z[r, lane(b0)] = 0.0
    for r in range(NDOF):  # Z = D_f r_v, from the packed lower triangle
        for c in range(r + 1):
            t = JD_DF + TRI[r, c]
            for b0 in range(nl):
                b = lane(b0)
                Z[r, b] += JD[t, b] * R[_QD0 + c, b]
            if c < r:
                for b0 in range(nl):
                    b = lane(b0)
                    Z[c, b] += JD[t, b] * R[_QD0 + r, b]
    for r in range(NDOF):  # Z = γh Z, then L⁻¹ Z
        for b0 in range(nl):
            b = lane(b0)
            Z[r, b] *= gh
        for k in range(r):
            t = JD_M + TRI[r, k]
            for b0 in range(nl):
                b = lane(b0)
                Z[r, b] -= JD[t, b] * Z[k, b]
        t = JD_M + TRI[r, r]
        for b0 in range(nl):
            b = lane(b0)
            Z[r, b] *= JD[t, b]
    for r in range(NDOF - 1, -1, -1):  # L⁻ᵀ Z, and k_v −= Z
        for k in range(r + 1, NDOF):
            t = JD_M + TRI[k, r]
            for b0 in range(nl):
                b = lane(b0)
                Z[r, b] -= JD[t, b] * Z[k, b]
        t = JD_M + TRI[r, r]
        for b0 in range(nl):
            b = lane(b0)
            Z[r, b] *= JD[t, b]
            Kk[_QD0 + r, b] -= Z[r, b]


@nb.njit(cache=True, error_model="numpy", inline="always")
def ros2_stage_lanes(stage, Y, F, K1, Y2, R, JD, P, h, nl, ny, ACC):
    """One stage of a ROS2 step (Verwer, Spee, Blom & Hundsdorfer 1999) of rows ``0 .. ny-1`` of ``nl`` lanes, after
    the caller has evaluated the derivative F at the stage's point (stage 0: f(t, y) with ``want_jd``; stage 1:
    f(t + h, Y2)). With W as in :func:`w_solve_lanes`:

    * stage 0: k1 = W⁻¹ f(t, y) into K1, and the stage-2 point Y2 = y + h k1;
    * stage 1: k2 = W⁻¹ (f(t + h, Y2) − 2 k1) (k2 is left in Y2), and y += h (3/2 k1 + 1/2 k2) in place in Y,
      accumulating ``y * 0`` into the four finiteness sums ACC (4, ·) (0 while y stays finite).

    R is scratch. For a free body in ground contact, stage 0 also factorises A = M + γh D_f in JD (frozen for the
    step: both stages solve with W at (t, y)).
    """
    fric = friction_in_w(P)
    gh = ROS2_GAMMA * h
    if stage == 0:
        w_solve_lanes(F, K1, JD, P, h, nl, ny)
        if fric:
            _factor_friction_w_lanes(JD, gh, nl)
            _friction_rows_lanes(F, K1, R, JD, gh, nl)
        for i in range(ny):
            for b0 in range(nl):
                b = lane(b0)
                Y2[i, b] = Y[i, b] + h * K1[i, b]
        return
    for i in range(ny):
        for b0 in range(nl):
            b = lane(b0)
            R[i, b] = F[i, b] - 2.0 * K1[i, b]
    w_solve_lanes(R, Y2, JD, P, h, nl, ny)
    if fric:  # (R's q rows are free now: k2's q rows are copied)
        _friction_rows_lanes(R, Y2, R, JD, gh, nl)
    for i in range(ny):
        for b0 in range(nl):
            b = lane(b0)
            yn = Y[i, b] + h * (1.5 * K1[i, b] + 0.5 * Y2[i, b])
            Y[i, b] = yn
            ACC[i & 3, b] += yn * 0.0


@nb.njit(cache=True, error_model="numpy")
def _rk4_body_step(X, UT, n, MT, im, has_M, P, h, OUT, JD, Kk, Y, ub, mb, ws, bad, gain):
    """One classical RK4 step of the body alone (inputs: rows 2n, 2n+1, 2n+2 of UT); X (50, 1) in place."""
    for i in range(NSTATES):
        Y[i, 0] = X[i, 0]
    if has_M:
        for i in range(NDOF):
            mb[i, 0] = MT[im, i]
    for stage in range(4):
        iu = 2 * n if stage == 0 else (2 * n + 2 if stage == 3 else 2 * n + 1)
        for i in range(NMUS):
            ub[i, 0] = UT[iu, i]
        eval_lane1(Y, ub, mb, bool(has_M), gain, P, OUT, JD, bool(False), ws, bad, 1, bool(True))  # noqa: UP018
        if bad[0] != 0.0:
            return 1
        wgt = 1.0 if (stage == 0 or stage == 3) else 2.0
        frac = 0.5 if stage < 2 else 1.0
        for i in range(NSTATES):
            Kk[i, 0] += wgt * OUT[i, 0]
            if stage < 3:
                Y[i, 0] = X[i, 0] + frac * h * OUT[i, 0]
    for i in range(NSTATES):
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
    X = x.reshape((NSTATES, 1))
    _, ub, mb, out, jd, ws, bad, gain = _block_scratch(1)
    k1 = np.zeros((NSTATES, 1))
    y2 = np.zeros((NSTATES, 1))
    r = np.zeros((NSTATES, 1))
    acc = np.zeros((4, 1))
    xprev = np.empty(NSTATES)
    for n in range(nsteps):
        for i in range(NSTATES):
            xprev[i] = X[i, 0]
        st = 0
        if method == METHOD_ROS2:
            if has_M:
                for i in range(NDOF):
                    mb[i, 0] = MT[n, i]
            for stage in range(2):  # stage 0 at (t_n, x) with u(t_n), stage 1 at (t_n + h, Y2) with u(t_n + h)
                for i in range(NMUS):
                    ub[i, 0] = UT[n + stage, i]
                eval_lane1(X if stage == 0 else y2, ub, mb, bool(has_M), gain, P, out, jd, bool(stage == 0), ws, bad, 1,
                           bool(True))  # fmt: skip  # noqa: UP018
                if bad[0] != 0.0:
                    st = 1
                    break
                ros2_stage_lanes(stage, X, out, k1, y2, r, jd, P, h, 1, NSTATES, acc)
        else:
            st = _rk4_body_step(X, UT, n, MT, 2 * n if has_M else 0, has_M, P, h, out, jd, k1, y2, ub, mb, ws, bad,
                                gain)  # fmt: skip
        finite = True
        for i in range(NSTATES):
            if not math.isfinite(X[i, 0]):
                finite = False
        if st != 0 or not finite:
            for i in range(NSTATES):
                X[i, 0] = xprev[i]
            return n
        if (n + 1) % nsub == 0:
            k = s0 + (n + 1) // nsub
            for i in range(NSTATES):
                XS[k, i] = X[i, 0]
    return -1


# ---- the body interface (nms_gym.body.interface) ------------------------------------------------------------------
class Gait2deHandle(NamedTuple):
    """gait2de as seen by compiled code built over the body interface: its packed parameters."""

    P: np.ndarray  # (NPACK,) float64, Gait2deParams.pack() (+ the held-trunk fields)


interface.register_body(
    Gait2deHandle,
    interface.BodyKernels(
        nx=NSTATES, nu=NMUS, nout=NOUT, o_force=O_FORCE, njd=NJD, nwork=NWORK, eval_lanes=eval_lanes,
        eval_lane1=eval_lane1, ros2_stage=ros2_stage_lanes,
    ),
)  # fmt: skip
