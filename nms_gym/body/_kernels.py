"""Compiled gait2de kernels (numba). One implementation of the model, called per state.

Everything the model computes is in :func:`dyn_one`; :func:`dyn_batch` loops it over a leading batch axis, and
the integrators in :mod:`nms_gym.body.integrate` and the closed loop call it per stage. Parameters arrive as the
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
CONTACT_POINTS = np.array([0, 7, 8, 9, 12, 13, 10, 11, 14, 15], dtype=np.int64)  # safety points, then heel/toe
STICK_POINTS = np.array([0, 7, 8, 9, 10, 11, 12, 13, 14, 15], dtype=np.int64)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _muscle(lce, a, lm, fmax, lceopt, peeslack, seeslack, ksee, P, ek, want_jd):
    """Hill muscle: returns (normalised SEE force, dLce/dt in Lceopt/s, d(dLce/dt)/dLce, d(dLce/dt)/dLm).

    The two derivatives are computed only when ``want_jd`` (else 0).
    """
    hill_a = P[S_A]
    b = P[S_DAMP]
    # series elastic element (normalised by Fmax); 1 N/m bidirectional linear term
    xs = lm - lce * lceopt - seeslack
    fsee = P[S_SEELIN] * xs / fmax
    dfsee = -lceopt * P[S_SEELIN] / fmax
    if xs > 0.0:
        fsee += ksee * xs * xs
        dfsee -= lceopt * 2.0 * ksee * xs
    # parallel elastic element
    xp = lce - peeslack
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


@nb.njit(cache=True, error_model="numpy")
def finite(v):
    """True if every entry of the 1-D array ``v`` is finite."""
    for i in range(v.shape[0]):
        if not math.isfinite(v[i]):
            return False
    return True


# workspace layout (float64 entries) used by dyn_core
W_Q, W_QD, W_MOM, W_CS, W_SN, W_DPHI = 0, 9, 18, 24, 31, 38
W_J = 45
W_POS = W_J + NPOINTS * 18
W_VEL = W_POS + NPOINTS * 2
W_ACC = W_VEL + NPOINTS * 2
W_GQ = W_ACC + NPOINTS * 2
W_A = W_GQ + 9
W_Z = W_A + 81
NWORK = W_Z + 9


@nb.njit(cache=True, error_model="numpy")
def dyn_one(x, u, M, has_M, P, out, jd, want_jd):
    """Evaluate gait2de at one state. Writes ``out`` (98) and, if ``want_jd``, the scalar Jacobians of each
    muscle's CE velocity: ``jd[i]`` = d(Lcedot_i)/dLce_i (1/s) and ``jd[16+i]`` = d(Lcedot_i)/dLm_i (1/(m s)).

    Returns 0 on success, 1 if x, u or M holds a non-finite value.
    """
    return dyn_core(x, u, M, has_M, P, out, jd, want_jd, np.empty(NWORK))


@nb.njit(cache=True, error_model="numpy")
def dyn_core(x, u, M, has_M, P, out, jd, want_jd, ws):
    """:func:`dyn_one` with a caller-provided workspace ``ws`` (NWORK floats): no allocation."""
    if not (finite(x) and finite(u) and (not has_M or finite(M))):
        return 1
    fixed = P[S_FIXED] != 0.0
    q = ws[W_Q : W_Q + 9]
    qd = ws[W_QD : W_QD + 9]
    for i in range(9):
        q[i] = x[i]
        qd[i] = x[9 + i]
    if fixed:
        for i in range(3):
            q[i] = P[S_TRUNK + i]
            qd[i] = 0.0

    # ---- muscles and joint moments ------------------------------------------------------------------------
    mom = ws[W_MOM : W_MOM + 6]
    for j in range(6):
        qj = q[3 + j]
        m = M[3 + j] if has_M else 0.0
        qmin = P[S_QMIN + j]
        qmax = P[S_QMAX + j]
        if qj > qmax:
            m = -P[S_K2] * (qj - qmax) ** 2  # replaces M (as in gait2de.c)
        elif qj < qmin:
            m = P[S_K2] * (qj - qmin) ** 2
        m -= P[S_B] * qd[3 + j] + P[S_K1] * qj
        mom[j] = m
    tact = P[S_TACT]
    ek = math.exp(-P[S_VK])
    tdeact = P[S_TDEACT]
    for i in range(16):
        r = OFF_MUS + i * NMCOL
        fmax = P[r + M_FMAX]
        lm = P[r + M_L0]
        side = 0 if i < 8 else 3
        for j in range(side, side + 3):
            lm -= P[r + M_D + j] * q[3 + j]
        a = x[34 + i]
        fsee, v, dv, dvm = _muscle(
            x[18 + i], a, lm, fmax, P[r + M_LCEOPT], P[r + M_PEESLACK], P[r + M_SEESLACK], P[r + M_KSEE], P, ek, want_jd
        )
        force = fsee * fmax
        out[O_FORCE + i] = force
        for j in range(side, side + 3):
            mom[j] += P[r + M_D + j] * force
        out[18 + i] = v
        if want_jd:
            jd[i] = dv
            jd[16 + i] = dvm
        ui = u[i]
        out[34 + i] = (ui - a) * (ui / tact + (1.0 - ui) / tdeact)
    for j in range(6):
        out[O_MOM + j] = mom[j]

    # ---- kinematics ------------------------------------------------------------------------------------------
    cs = ws[W_CS : W_CS + NSEG]
    sn = ws[W_SN : W_SN + NSEG]
    dphi = ws[W_DPHI : W_DPHI + NSEG]
    for k in range(NSEG):
        ph = 0.0
        dphi[k] = 0.0
        for c in range(4):
            j = CHAIN[k, c]
            if j >= 0:
                ph += q[j]
                dphi[k] += qd[j]
        cs[k] = math.cos(ph)
        sn[k] = math.sin(ph)
    J = ws[W_J : W_J + NPOINTS * 18].reshape((NPOINTS, 2, 9))
    pos = ws[W_POS : W_POS + NPOINTS * 2].reshape((NPOINTS, 2))
    vel = ws[W_VEL : W_VEL + NPOINTS * 2].reshape((NPOINTS, 2))
    acc = ws[W_ACC : W_ACC + NPOINTS * 2].reshape((NPOINTS, 2))  # Jdot qdot
    for i in range(W_ACC, W_ACC + NPOINTS * 2):
        ws[i] = 0.0
    for p in range(NPOINTS):
        px = q[0]
        py = q[1]
        vx = qd[0]
        vy = qd[1]
        for c in range(PT_NDOF[p]):
            j = PT_DOFS[p, c]
            J[p, 0, j] = 0.0
            J[p, 1, j] = 0.0
        J[p, 0, 0] = 1.0
        J[p, 1, 1] = 1.0
        for ks in range(3):
            k = PT_SEGS[p, ks]
            if k < 0:
                break
            a = P[OFF_PA + p * NSEG + k]
            b = P[OFF_PB + p * NSEG + k]
            c = cs[k]
            s = sn[k]
            rx = a * c - b * s
            ry = a * s + b * c
            px += rx
            py += ry
            wx = -ry
            wy = rx
            for cc in range(4):
                j = CHAIN[k, cc]
                if j >= 0:
                    J[p, 0, j] += wx
                    J[p, 1, j] += wy
            vx += wx * dphi[k]
            vy += wy * dphi[k]
            d2 = dphi[k] * dphi[k]
            acc[p, 0] -= rx * d2
            acc[p, 1] -= ry * d2
        pos[p, 0] = px
        pos[p, 1] = py
        vel[p, 0] = vx
        vel[p, 1] = vy
    for i in range(10):
        p = STICK_POINTS[i]
        out[O_STICK + 2 * i] = pos[p, 0]
        out[O_STICK + 2 * i + 1] = pos[p, 1]

    # ---- generalised forces ------------------------------------------------------------------------------------
    Q = ws[W_GQ : W_GQ + 9]
    for j in range(9):
        Q[j] = 0.0
    g = P[S_G]
    for i in range(NSEG):  # gravity and velocity-product terms of each body CM (points 0..6)
        m = P[S_MASS + i]
        fx = -m * acc[i, 0]
        fy = -m * g - m * acc[i, 1]
        for c in range(PT_NDOF[i]):
            j = PT_DOFS[i, c]
            Q[j] += J[i, 0, j] * fx + J[i, 1, j] * fy
    for grf_i in range(6):
        out[O_GRF + grf_i] = 0.0
    ck = P[S_CK]
    cc_ = P[S_CC]
    clin = P[S_CLIN]
    mu = P[S_MU]
    v0 = P[S_V0]
    for ci in range(10):
        p = CONTACT_POINTS[ci]
        y = pos[p, 1]
        d = 0.5 * (abs(y) - y)
        fy = (ck * d * d * d - clin * y) * (1.0 - cc_ * vel[p, 1])
        fx = -mu * fy * (2.0 / (1.0 + math.exp(-vel[p, 0] / v0)) - 1.0)
        for c in range(PT_NDOF[p]):
            j = PT_DOFS[p, c]
            Q[j] += J[p, 0, j] * fx + J[p, 1, j] * fy
        if ci >= 6:
            side = 0 if ci < 8 else 3
            out[O_GRF + side] += fx
            out[O_GRF + side + 1] += fy
            out[O_GRF + side + 2] += pos[p, 0] * fy - pos[p, 1] * fx
    if has_M:
        for c in range(PT_NDOF[0]):  # M1, M2 act at the trunk CM
            j = PT_DOFS[0, c]
            Q[j] += J[0, 0, j] * M[0] + J[0, 1, j] * M[1]
        Q[2] += M[2]
    for j in range(6):
        Q[3 + j] += mom[j]

    # ---- mass matrix and solve ---------------------------------------------------------------------------------
    j0 = 3 if fixed else 0
    n = 9 - j0
    A = ws[W_A : W_A + n * n].reshape((n, n))
    for i in range(n * n):
        ws[W_A + i] = 0.0
    for i in range(NSEG):
        m = P[S_MASS + i]
        inertia = P[S_INER + i]
        nd = PT_NDOF[i]
        for r in range(nd):
            jr = PT_DOFS[i, r]
            if jr < j0:
                continue
            for c in range(r + 1):
                jc = PT_DOFS[i, c]
                if jc < j0:
                    continue
                A[jr - j0, jc - j0] += m * (J[i, 0, jr] * J[i, 0, jc] + J[i, 1, jr] * J[i, 1, jc])
        for c1 in range(4):  # rotational inertia: s_i s_i^T over the chain of body i
            jr = CHAIN[i, c1]
            if jr < j0:
                continue
            for c2 in range(4):
                jc = CHAIN[i, c2]
                if jc < j0 or jc > jr:
                    continue
                A[jr - j0, jc - j0] += inertia
    # Cholesky (lower) in place, then forward/back substitution
    for c in range(n):
        s = A[c, c]
        for k in range(c):
            s -= A[c, k] * A[c, k]
        s = math.sqrt(s)
        A[c, c] = s
        for r in range(c + 1, n):
            t = A[r, c]
            for k in range(c):
                t -= A[r, k] * A[c, k]
            A[r, c] = t / s
    z = ws[W_Z : W_Z + n]
    for r in range(n):
        t = Q[j0 + r]
        for k in range(r):
            t -= A[r, k] * z[k]
        z[r] = t / A[r, r]
    for r in range(n - 1, -1, -1):
        t = z[r]
        for k in range(r + 1, n):
            t -= A[k, r] * z[k]
        z[r] = t / A[r, r]
    for j in range(9):
        out[j] = qd[j]
        out[9 + j] = 0.0
    for r in range(n):
        out[9 + j0 + r] = z[r]
    return 0


@nb.njit(cache=True, error_model="numpy")
def dyn_batch(X, U, MM, has_M, P, OUT, JD, want_jd):
    """Loop :func:`dyn_one` over rows. Returns -1, or the first row whose input is non-finite."""
    ws = np.empty(NWORK)
    for n in range(X.shape[0]):
        if dyn_core(X[n], U[n], MM[n if has_M else 0], has_M, P, OUT[n], JD[n], want_jd, ws) != 0:
            return n
    return -1


# ---- fixed-step integrators -----------------------------------------------------------------------------------
ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
METHOD_ROS2 = 0
METHOD_RK4 = 1


@nb.njit(cache=True, error_model="numpy")
def ros2_solve_body(r, k, jd, P, h):
    """Solve W k = r for the 50 body rows, W = I - gamma h J_W.

    J_W is zero except in the 16 CE-length rows, where it holds each muscle's own scalar derivatives:
    d(Lcedot)/dLce (its stabilising, negative part) and d(Lcedot)/dLm times dLm/dq (the path-length coupling
    that makes the fast CE mode follow the moving joints). The other rows stay explicit (k = r). W is
    block-triangular, so the solve is a division per muscle. Any W keeps ROS2 second-order.
    """
    for i in range(18):
        k[i] = r[i]
    for i in range(34, 50):
        k[i] = r[i]
    gh = ROS2_GAMMA * h
    for i in range(16):
        base = OFF_MUS + i * NMCOL + M_D
        side = 0 if i < 8 else 3
        lm_rate = 0.0
        for j in range(side, side + 3):
            lm_rate -= P[base + j] * k[3 + j]
        k[18 + i] = (r[18 + i] + gh * jd[16 + i] * lm_rate) / (1.0 - gh * min(jd[i], 0.0))


@nb.njit(cache=True, error_model="numpy")
def _ros2_body_step(x, u0, u1, M, has_M, P, h, out, jd, k1, y2, r, ws):
    """One ROS2 step (Verwer, Spee, Blom & Hundsdorfer 1999) of the body alone; x is updated in place."""
    if dyn_core(x, u0, M, has_M, P, out, jd, True, ws) != 0:
        return 1
    ros2_solve_body(out, k1, jd, P, h)
    for i in range(50):
        y2[i] = x[i] + h * k1[i]
    if dyn_core(y2, u1, M, has_M, P, out, jd[32:], False, ws) != 0:
        return 1
    for i in range(50):
        r[i] = out[i] - 2.0 * k1[i]
    ros2_solve_body(r, y2, jd, P, h)  # y2 now holds k2
    for i in range(50):
        x[i] += h * (1.5 * k1[i] + 0.5 * y2[i])
    return 0


@nb.njit(cache=True, error_model="numpy")
def _rk4_body_step(x, u0, uh, u1, M, has_M, P, h, out, jd, k, y, ws):
    """One classical RK4 step of the body alone; x is updated in place."""
    for i in range(50):
        y[i] = x[i]
    for stage in range(4):
        uu = u0 if stage == 0 else (u1 if stage == 3 else uh)
        if dyn_core(y, uu, M, has_M, P, out, jd, False, ws) != 0:
            return 1
        wgt = 1.0 if (stage == 0 or stage == 3) else 2.0
        frac = 0.5 if stage < 2 else 1.0
        for i in range(50):
            k[i] += wgt * out[i]
            if stage < 3:
                y[i] = x[i] + frac * h * out[i]
    for i in range(50):
        x[i] += h / 6.0 * k[i]
        k[i] = 0.0
    return 0


@nb.njit(cache=True, error_model="numpy")
def simulate_body(x, UT, MT, has_M, P, h, nsteps, nsub, method, XS, s0):
    """Integrate ``nsteps`` steps from x (in place), storing every ``nsub``-th state into XS[s0 + ...].

    UT/MT hold the inputs at the step boundaries (ROS2: rows n, n+1) or half steps (RK4: rows 2n, 2n+1, 2n+2).
    Returns -1, or the index of the step at which the state became non-finite (x then holds the last finite
    state).
    """
    out = np.empty(NOUT)
    jd = np.empty(48)
    a = np.zeros(50)
    b = np.zeros(50)
    c = np.zeros(50)
    xprev = np.empty(50)
    ws = np.empty(NWORK)
    for n in range(nsteps):
        for i in range(50):
            xprev[i] = x[i]
        if method == METHOD_ROS2:
            st = _ros2_body_step(x, UT[n], UT[n + 1], MT[n if has_M else 0], has_M, P, h, out, jd, a, b, c, ws)
        else:
            st = _rk4_body_step(
                x, UT[2 * n], UT[2 * n + 1], UT[2 * n + 2], MT[2 * n if has_M else 0], has_M, P, h, out, jd, a, b, ws
            )
        if st != 0 or not finite(x):
            for i in range(50):
                x[i] = xprev[i]
            return n
        if (n + 1) % nsub == 0:
            k = s0 + (n + 1) // nsub
            for i in range(50):
                XS[k, i] = x[i]
    return -1
