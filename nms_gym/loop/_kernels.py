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

from ..body._kernels import NOUT, NWORK, O_FORCE, dyn_core, finite, ros2_solve_body
from ..neural.cpg import cpg_derivative, cpg_layers, injected_currents, mlr_at, sensory

NB = 50  # body states
NCS = 4  # states per CPG
NLAY = 6  # recorded layer outputs per CPG: PF_F, PF_E, MN_F, MN_E, SN_F, SN_E


@nb.njit(cache=True, error_model="numpy")
def loop_deriv(y, t, e, sysm, mods, phi_hold, use_hold, dy, jd, want_jd, wk):
    """Derivative ``dy`` of env ``e``'s combined state ``y`` at time ``t``; also fills its excitations and layers.

    ``sysm = (CMD, PB, PC, jdof, wmap)`` (commands, body and CPG parameters, coupling), ``mods = (GAIN, TONIC,
    TAMP, TFREQ, TPHASE)`` (the modifier rows), ``wk = (U, LAY, out, ws, m4, o4, s2)`` (outputs and scratch).
    ``phi_hold`` holds the (delayed) joint angle per CPG when ``use_hold``; otherwise the sensory neurons read
    the joint angle in ``y``. Returns the body kernel status (0 = ok).
    """
    CMD, PB, PC, jdof, wmap = sysm
    gain, tonic, tamp, tfreq, tphase = mods[0][e], mods[1][e], mods[2][e], mods[3][e], mods[4][e]
    U, LAY, out, ws, m4, o4, s2 = wk
    cmd, u, lay = CMD[e], U[e], LAY[e]
    ncpg = jdof.shape[0]
    for i in range(16):
        u[i] = 0.0
    for c in range(ncpg):
        phi = phi_hold[c] if use_hold else y[jdof[c]]
        pf = PC[c, 0]
        pe = PC[c, 1]
        sensory(phi, pf, s2)
        sn_f = s2[0]
        sensory(phi, pe, s2)
        sn_e = s2[1]
        mlr_at(t, cmd[c], m4)
        yc = y[NB + NCS * c : NB + NCS * (c + 1)]
        cpg_layers(yc, m4[2], m4[3], sn_f, sn_e, pf, o4)
        pf_f = o4[0]
        mn_f = o4[2]
        cpg_layers(yc, m4[2], m4[3], sn_f, sn_e, pe, o4)
        pf_e = o4[1]
        mn_e = o4[3]
        lay[c, 0] = pf_f
        lay[c, 1] = pf_e
        lay[c, 2] = mn_f
        lay[c, 3] = mn_e
        lay[c, 4] = sn_f
        lay[c, 5] = sn_e
        i_f, i_e = injected_currents(t, m4[0], pf)
        cpg_derivative(yc, i_f, i_e, m4[1], pf, dy[NB + NCS * c : NB + NCS * (c + 1)])
        for i in range(16):
            u[i] += wmap[c, 0, i] * mn_f + wmap[c, 1, i] * mn_e
    tw = 2.0 * math.pi * tfreq * t
    for i in range(16):
        v = gain[i] * u[i] + tonic[i]
        if tamp[i] != 0.0:
            v += tamp[i] * math.sin(tw + tphase[i])
        u[i] = min(max(v, 0.0), 1.0)
    st = dyn_core(y[:NB], u, u, False, PB, out, jd, want_jd, ws)
    for i in range(NB):
        dy[i] = out[i]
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
    state is then left at the last finite value and not advanced further).
    """
    n = Y.shape[0]
    ny = Y.shape[1]
    ncpg = jdof.shape[0]
    hl = HIST.shape[2]
    f = np.empty(ny)
    k1 = np.empty(ny)
    y2 = np.empty(ny)
    r = np.empty(ny)
    yprev = np.empty(ny)
    out = np.empty(NOUT)
    jd = np.empty(48)
    ws = np.empty(NWORK)
    m4 = np.empty(4)
    o4 = np.empty(4)
    s2 = np.empty(2)
    hold = np.empty(ncpg)
    sysm = (CMD, PB, PC, jdof, wmap)
    mods = (GAIN, TONIC, TAMP, TFREQ, TPHASE)
    wk = (U, LAY, out, ws, m4, o4, s2)
    for e in range(n):
        y = Y[e]
        STATUS[e] = 0
        d = DELAY[e]
        use_hold = d > 0
        for c in range(ncpg):  # the delayed angles as of now (also used when nsub = 0)
            hold[c] = HIST[e, c, (HPOS[e] - d + hl) % hl]
        for s in range(nsub):
            t = T[e]
            for c in range(ncpg):  # sensory history (delay line), sampled at the substep start
                HIST[e, c, HPOS[e]] = y[jdof[c]]
                hold[c] = HIST[e, c, (HPOS[e] - d + hl) % hl]
            HPOS[e] = (HPOS[e] + 1) % hl
            for i in range(ny):
                yprev[i] = y[i]
            st = loop_deriv(y, t, e, sysm, mods, hold, use_hold, f, jd, True, wk)
            if st == 0:
                ros2_solve_body(f, k1, jd, PB, h)
                for i in range(NB, ny):
                    k1[i] = f[i]
                for i in range(ny):
                    y2[i] = y[i] + h * k1[i]
                st = loop_deriv(y2, t + h, e, sysm, mods, hold, use_hold, f, jd[32:], False, wk)
            if st == 0:
                for i in range(ny):
                    r[i] = f[i] - 2.0 * k1[i]
                ros2_solve_body(r, y2, jd, PB, h)
                for i in range(NB, ny):
                    y2[i] = r[i]
                for i in range(ny):
                    y[i] += h * (1.5 * k1[i] + 0.5 * y2[i])
                T[e] = t + h
            if st != 0 or not finite(y):
                for i in range(ny):
                    y[i] = yprev[i]
                T[e] = t
                STATUS[e] = 1 + s
                break
        # outputs at the final state (one more evaluation; its derivative is discarded)
        loop_deriv(y, T[e], e, sysm, mods, hold, use_hold, f, jd, False, wk)
        for i in range(16):
            FORCE[e, i] = out[O_FORCE + i]
