"""Compiled closed loop: CPGs → motoneurons → muscles → joint angles → sensory neurons → CPGs.

The combined state of one environment is ``y = [x_body (50) | CPG 0 (4) | CPG 1 (4) | ...]``. Neural and body
states advance together in one fixed-step ROS2 scheme (see :mod:`nms_gym.body.integrate`): the CE-length rows of
the body are linearly implicit, every other row (multibody, activations, neurons) explicit. This module only
composes the body kernels (:mod:`nms_gym.body._kernels`) and the neural kernels (:mod:`nms_gym.neural.cpg`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..body._kernels import NOUT, NWORK, O_FORCE, dyn_core_inline, ros2_solve_body, row_finite
from ..neural.cpg import kick_currents, mlr_values, mn_output, pf_output, rg_rates, sn_output
from ..neural.params import P_SN_ALPHA_E, P_SN_ALPHA_F, P_SN_THETA_E, P_SN_THETA_F

NB = 50  # body states
NCS = 4  # states per CPG
NLAY = 6  # recorded layer outputs per CPG: PF_F, PF_E, MN_F, MN_E, SN_F, SN_E


@nb.njit(cache=True, error_model="numpy", inline="always")
def loop_deriv(Ys, iy, t, e, CMD, cl, PB, PC, npc, jdof, wmap, mods, hold, use_hold, DY, jd, want_jd, U, LAY, OUT, ws):
    """Derivative ``DY[0]`` of env ``e``'s combined state ``Ys[iy]`` at time ``t``; also fills its excitations
    ``U[e]``, layer outputs ``LAY[e]`` and the body outputs ``OUT[0]``.

    ``CMD``: the packed MLR commands, flat (env, CPG, ``cl`` entries); ``PC``: the CPG parameters, flat (CPG, side,
    ``npc`` entries; side 0 drives the flexor MN and SN, side 1 the extensor); ``mods = (GAIN, TONIC, TAMP,
    TFREQ, TPHASE)``, the modifier rows. ``hold`` holds the (delayed) joint angle per CPG when ``use_hold``;
    otherwise the sensory neurons read the joint angle in the state. Everything is addressed by offset (no array
    views: each costs an allocation in numba). Returns the body kernel status (0 = ok).
    """
    gain, tonic, tamp, tfreq, tphase = mods
    ncpg = jdof.shape[0]
    for i in range(16):
        U[e, i] = 0.0
    for c in range(ncpg):
        phi = hold[c] if use_hold else Ys[iy, jdof[c]]
        of = 2 * c * npc
        oe = of + npc
        sn_f = sn_output(phi, PC[of + P_SN_ALPHA_F], PC[of + P_SN_THETA_F])
        sn_e = sn_output(phi, PC[oe + P_SN_ALPHA_E], PC[oe + P_SN_THETA_E])
        i_inj, sigma_s, alpha, theta = mlr_values(t, CMD, (e * ncpg + c) * cl)
        b = NB + NCS * c
        v_f = Ys[iy, b]
        v_e = Ys[iy, b + 2]
        pf_f = pf_output(v_f, alpha, theta, PC, of)
        pf_e = pf_output(v_e, alpha, theta, PC, oe)
        mn_f = mn_output(pf_f, sn_f, PC, of)
        mn_e = mn_output(pf_e, sn_e, PC, oe)
        LAY[e, c, 0] = pf_f
        LAY[e, c, 1] = pf_e
        LAY[e, c, 2] = mn_f
        LAY[e, c, 3] = mn_e
        LAY[e, c, 4] = sn_f
        LAY[e, c, 5] = sn_e
        i_f, i_e = kick_currents(t, i_inj, PC, of)
        DY[0, b], DY[0, b + 1], DY[0, b + 2], DY[0, b + 3] = rg_rates(
            v_f, Ys[iy, b + 1], v_e, Ys[iy, b + 3], i_f, i_e, sigma_s, PC, of
        )
        for i in range(16):
            U[e, i] += wmap[c, 0, i] * mn_f + wmap[c, 1, i] * mn_e
    tw = 2.0 * math.pi * tfreq[e] * t
    for i in range(16):
        v = gain[e, i] * U[e, i] + tonic[e, i]
        if tamp[e, i] != 0.0:
            v += tamp[e, i] * math.sin(tw + tphase[e, i])
        U[e, i] = min(max(v, 0.0), 1.0)
    st = dyn_core_inline(Ys, iy, U, e, U, e, False, PB, OUT, 0, jd, want_jd, ws)
    for i in range(NB):
        DY[0, i] = OUT[0, i]
    return st


@nb.njit(cache=True, error_model="numpy")
def loop_run(
    Y, T, h, nsub, CMD, PB, PC, jdof, wmap, GAIN, TONIC, TAMP, TFREQ, TPHASE, DELAY, HIST, HPOS, U, LAY, FORCE, STATUS
):
    """Advance every environment ``e`` by ``nsub`` ROS2 substeps of ``h`` seconds, in place.

    Per env: ``Y[e]`` state, ``T[e]`` episode time (advanced), ``CMD[e]`` packed MLR commands (n_cpg, L), the
    modifier rows, ``HIST[e]`` the joint-angle ring buffer (n_cpg, L_hist) with write position ``HPOS[e]``.
    Outputs at the final state: ``U[e]`` excitations, ``LAY[e]`` layer outputs, ``FORCE[e]`` muscle forces (N).
    ``STATUS[e]`` is set to 0, or to 1 + the substep index at which the state became non-finite (the env's
    state is then left at the last finite value and not advanced further). CMD and PC must be C-contiguous.

    Returns -1, or (advancing nothing) the first env whose sensory delay is outside [0, L_hist).
    """
    n = Y.shape[0]
    ny = Y.shape[1]
    ncpg = jdof.shape[0]
    hl = HIST.shape[2]
    for e in range(n):
        if DELAY[e] < 0 or DELAY[e] >= hl:
            return e
    cmd = CMD.reshape(-1)
    cl = CMD.shape[2]
    pc = PC.reshape(-1)
    npc = PC.shape[2]
    F = np.empty((1, ny))
    K1 = np.empty((1, ny))
    Y2 = np.empty((1, ny))
    R = np.empty((1, ny))
    yprev = np.empty(ny)
    out = np.empty((1, NOUT))
    jd = np.empty(32)
    ws = np.empty(NWORK)
    hold = np.empty(ncpg)
    mods = (GAIN, TONIC, TAMP, TFREQ, TPHASE)
    for e in range(n):
        STATUS[e] = 0
        d = DELAY[e]
        use_hold = d > 0
        for c in range(ncpg):  # the delayed angles as of now (also used when nsub = 0)
            hold[c] = HIST[e, c, (HPOS[e] - d + hl) % hl]
        # Evaluations 2s and 2s + 1 are the two ROS2 stages of substep s; evaluation 2 nsub gives the outputs at
        # the final state (its derivative is discarded). One call site, so that the inlined model is compiled once.
        last = 2 * nsub
        t = T[e]
        k = 0
        while k <= last:
            second = k % 2 == 1
            if not second and k < last:  # start of substep k // 2
                t = T[e]
                for c in range(ncpg):  # sensory history (delay line), sampled at the substep start
                    HIST[e, c, HPOS[e]] = Y[e, jdof[c]]
                    hold[c] = HIST[e, c, (HPOS[e] - d + hl) % hl]
                HPOS[e] = (HPOS[e] + 1) % hl
                for i in range(ny):
                    yprev[i] = Y[e, i]
            src = Y2 if second else Y
            st = loop_deriv(src, 0 if second else e, t + h if second else T[e], e, cmd, cl, PB, pc, npc, jdof, wmap,
                            mods, hold, use_hold, F, jd, k < last and not second, U, LAY, out, ws)  # fmt: skip
            if k == last:
                break
            if st == 0 and not second:
                ros2_solve_body(F, 0, K1, 0, jd, PB, h)
                for i in range(NB, ny):
                    K1[0, i] = F[0, i]
                for i in range(ny):
                    Y2[0, i] = Y[e, i] + h * K1[0, i]
            elif st == 0:
                for i in range(ny):
                    R[0, i] = F[0, i] - 2.0 * K1[0, i]
                ros2_solve_body(R, 0, Y2, 0, jd, PB, h)
                for i in range(NB, ny):
                    Y2[0, i] = R[0, i]
                for i in range(ny):
                    Y[e, i] += h * (1.5 * K1[0, i] + 0.5 * Y2[0, i])
                T[e] = t + h
            if st != 0 or (second and not row_finite(Y, e, ny)):
                for i in range(ny):
                    Y[e, i] = yprev[i]
                T[e] = t
                STATUS[e] = 1 + k // 2
                k = last  # the outputs at the last finite state
                continue
            k += 1
        for i in range(16):
            FORCE[e, i] = out[0, O_FORCE + i]
    return -1
