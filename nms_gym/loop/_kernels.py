"""Compiled closed loop: CPGs → motoneurons → muscles → joint angles → sensory neurons → CPGs.

The combined state of one environment is ``y = [x_body (50) | CPG 0 (4) | CPG 1 (4) | ...]``. Neural and body
states advance together in one fixed-step ROS2 scheme (see :mod:`nms_gym.body.integrate`): the CE-length rows of
the body are linearly implicit, every other row (multibody, activations, neurons) explicit. This module only
composes the body kernels (:mod:`nms_gym.body._kernels`) and the neural kernels (:mod:`nms_gym.neural.cpg`).

Environments are advanced in blocks of ``LANES``: a block's states are copied into a structure-of-arrays block
(one row per state entry, one column, "lane", per environment), every stage of the model is a loop over the
lanes (vectorised by LLVM), and the block is copied back after the last substep. :func:`loop_run` does this for
any number of environments; :func:`loop_run1` runs the same implementation one environment at a time with the
lane count fixed to 1, which compiles to scalar code (faster for a single environment). Both give bit-identical
results.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .._borrow import borrow
from .._vmath import lane, vsincos
from ..body._kernels import LANES, NOUT, NWORK, O_FORCE, dyn_lane1, dyn_lanes, ros2_solve_lanes
from ..neural.cpg import kick_currents, mlr_constant, mlr_values, mn_output, pf_output, rg_rates, sn_output
from ..neural.params import P_SN_ALPHA_E, P_SN_ALPHA_F, P_SN_THETA_E, P_SN_THETA_F

NB = 50  # body states
NCS = 4  # states per CPG
NLAY = 6  # recorded layer outputs per CPG: PF_F, PF_E, MN_F, MN_E, SN_F, SN_E


@nb.njit(cache=True, error_model="numpy", inline="always")
def _mlr_into(MV, c, b, t, CMD, o):
    """Rows ``4 c .. 4 c + 3`` of lane ``b`` of ``MV`` = (i_inj, σs, α_MLR, θ_MLR) of the packed command at
    ``CMD[o:]`` at time ``t``."""
    MV[4 * c, b], MV[4 * c + 1, b], MV[4 * c + 2, b], MV[4 * c + 3, b] = mlr_values(t, CMD, o)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _loop_deriv(YS, TS, tshift, e0, nl, CMD, cl, PB, PC, npc, jdof, wmap, tremor, MODS, HOLD, DELAY, DY, JD,
                want_jd, UB, LAYB, OB, WS, BAD, MV, CONSTC, full):  # fmt: skip
    """Derivative ``DY`` of the combined states ``YS`` of lanes ``0 .. nl-1`` (environments ``e0 ..``) at times
    ``TS + tshift``; also fills their excitations ``UB``, layer outputs ``LAYB`` (row ``6 c + k``) and body
    outputs ``OB``. ``BAD``: NaN where a lane's body input was non-finite.

    ``CMD``: the packed MLR commands, flat (env, CPG, ``cl`` entries); ``PC``: the CPG parameters, flat (CPG, side,
    ``npc`` entries; side 0 drives the flexor MN and SN, side 1 the extensor). ``MODS``: the modifier block, rows
    ``[gain (16) | tonic (16) | tremor amplitude (16) | tremor phase (16) | tremor frequency (1)]``; ``tremor``:
    whether any lane has a tremor amplitude. ``HOLD`` (n_cpg, lanes): the delayed joint angles, read by the sensory
    neurons of lanes whose ``DELAY`` is positive (the others read the joint angle in the state). ``MV``: scratch.
    ``full`` False (the outputs at the final state): excitations, layer outputs and the body's muscle outputs only;
    the body rows of DY are not written.
    """
    ncpg = jdof.shape[0]
    # MLR commands: per lane, scalar (step schedules are lookups); constant commands were evaluated at the block
    # start (CONSTC)
    for b in range(nl):
        if not CONSTC[b]:
            t = TS[b] + tshift
            for c in range(ncpg):
                _mlr_into(MV, c, b, t, CMD, ((e0 + b) * ncpg + c) * cl)
    # sensory inputs: the delayed joint angle where a lane has a delay
    for c in range(ncpg):
        jc = jdof[c]
        for b0 in range(nl):
            b = lane(b0)
            MV[4 * ncpg + c, b] = HOLD[c, b] if DELAY[e0 + b] > 0 else YS[jc, b]
    for i in range(16):
        for b0 in range(nl):
            UB[i, lane(b0)] = 0.0
    for c in range(ncpg):
        of = 2 * c * npc
        oe = of + npc
        sn_af = PC[of + P_SN_ALPHA_F]
        sn_tf = PC[of + P_SN_THETA_F]
        sn_ae = PC[oe + P_SN_ALPHA_E]
        sn_te = PC[oe + P_SN_THETA_E]
        y0 = NB + NCS * c
        lay = NLAY * c
        for b0 in range(nl):
            b = lane(b0)
            t = TS[b] + tshift
            phi = MV[4 * ncpg + c, b]
            sn_f = sn_output(phi, sn_af, sn_tf)
            sn_e = sn_output(phi, sn_ae, sn_te)
            alpha = MV[4 * c + 2, b]
            theta = MV[4 * c + 3, b]
            v_f = YS[y0, b]
            v_e = YS[y0 + 2, b]
            pf_f = pf_output(v_f, alpha, theta, PC, of)
            pf_e = pf_output(v_e, alpha, theta, PC, oe)
            mn_f = mn_output(pf_f, sn_f, PC, of)
            mn_e = mn_output(pf_e, sn_e, PC, oe)
            LAYB[lay, b] = pf_f
            LAYB[lay + 1, b] = pf_e
            LAYB[lay + 2, b] = mn_f
            LAYB[lay + 3, b] = mn_e
            LAYB[lay + 4, b] = sn_f
            LAYB[lay + 5, b] = sn_e
            i_f, i_e = kick_currents(t, MV[4 * c, b], PC, of)
            DY[y0, b], DY[y0 + 1, b], DY[y0 + 2, b], DY[y0 + 3, b] = rg_rates(
                v_f, YS[y0 + 1, b], v_e, YS[y0 + 3, b], i_f, i_e, MV[4 * c + 1, b], PC, of
            )
        for i in range(16):
            wf = wmap[c, 0, i]
            we = wmap[c, 1, i]
            if wf != 0.0 or we != 0.0:
                for b0 in range(nl):
                    b = lane(b0)
                    UB[i, b] += wf * LAYB[lay + 2, b] + we * LAYB[lay + 3, b]
    # modifiers (impairments): MN gain, tonic drive, tremor; then the clip to [0, 1]
    for i in range(16):
        for b0 in range(nl):
            b = lane(b0)
            v = MODS[i, b] * UB[i, b] + MODS[16 + i, b]
            if tremor:
                amp = MODS[32 + i, b]
                s, _ = vsincos(2.0 * math.pi * MODS[64, b] * (TS[b] + tshift) + MODS[48 + i, b])
                v = (v + amp * s) if amp != 0.0 else v
            UB[i, b] = min(max(v, 0.0), 1.0)
    if nl == 1:
        dyn_lane1(YS, UB, UB, False, PB, OB, JD, want_jd, WS, BAD, full)
    else:
        dyn_lanes(YS, UB, UB, False, PB, OB, JD, want_jd, WS, BAD, nl, full)
    if not full:
        return
    for i in range(NB):
        for b0 in range(nl):
            b = lane(b0)
            DY[i, b] = OB[i, b]


@nb.njit(cache=True, error_model="numpy", inline="always")
def _loop_block(Y, T, h, nsub, CMD, cl, PB, PC, npc, jdof, wmap, GAIN, TONIC, TAMP, TFREQ, TPHASE, DELAY, HIST, HPOS,
                U, LAY, FORCE, STATUS, e0, nl, S):  # fmt: skip
    """Advance environments ``e0 .. e0+nl-1`` by ``nsub`` substeps (see :func:`loop_run`); ``S``: the scratch
    blocks (:func:`_scratch`)."""
    YB, F, K1, Y2, R, YP, UB, OB, JD, WS, BAD, ACC, RUN, TB, TP, MODS, HOLD, LAYB, MV, CONSTC = S
    # borrowed views (no reference counting, :mod:`nms_gym._borrow`): their owners, the scratch tuple S and the
    # arguments, must stay alive in the caller for the whole block (loop_run and loop_run1 hold S in a variable that
    # they use again after each block; never pass a temporary _scratch(...) here)
    YB, F, K1, Y2, R, YP, UB, OB, JD, WS = (borrow(YB), borrow(F), borrow(K1), borrow(Y2), borrow(R), borrow(YP),
                                            borrow(UB), borrow(OB), borrow(JD), borrow(WS))  # fmt: skip
    BAD, ACC, RUN, TB, TP, MODS, HOLD, LAYB, MV, CONSTC = (borrow(BAD), borrow(ACC), borrow(RUN), borrow(TB),
                                                          borrow(TP), borrow(MODS), borrow(HOLD), borrow(LAYB),
                                                          borrow(MV), borrow(CONSTC))  # fmt: skip
    CMD, PB, PC, jdof, wmap, DELAY = borrow(CMD), borrow(PB), borrow(PC), borrow(jdof), borrow(wmap), borrow(DELAY)
    ny = Y.shape[1]
    ncpg = jdof.shape[0]
    hl = HIST.shape[2]
    tremor = False
    for b in range(nl):
        e = e0 + b
        for i in range(ny):
            YB[i, b] = Y[e, i]
        TB[b] = T[e]
        RUN[b] = True
        STATUS[e] = 0
        for i in range(16):
            MODS[i, b] = GAIN[e, i]
            MODS[16 + i, b] = TONIC[e, i]
            MODS[32 + i, b] = TAMP[e, i]
            MODS[48 + i, b] = TPHASE[e, i]
            tremor = tremor or TAMP[e, i] != 0.0
        MODS[64, b] = TFREQ[e]
        d = DELAY[e]
        for c in range(ncpg):  # the delayed angles as of now (also used when nsub = 0)
            HOLD[c, b] = HIST[e, c, (HPOS[e] - d + hl) % hl]
        const = True
        for c in range(ncpg):
            const = const and mlr_constant(CMD, (e * ncpg + c) * cl)
        CONSTC[b] = const
        if const:  # the same values at every time
            for c in range(ncpg):
                _mlr_into(MV, c, b, 0.0, CMD, (e * ncpg + c) * cl)
    # Evaluations 2s and 2s + 1 are the two ROS2 stages of substep s; evaluation 2 nsub gives the outputs at the
    # final state (its derivative is discarded). One call site, so that the inlined model is compiled once.
    nstop = 0
    last = 2 * nsub
    for k in range(last + 1):
        s = k // 2
        second = k % 2 == 1
        if k == last:
            _loop_deriv(YB, TB, 0.0, e0, nl, CMD, cl, PB, PC, npc, jdof, wmap, tremor, MODS, HOLD, DELAY, F, JD, False,
                        UB, LAYB, OB, WS, BAD, MV, CONSTC, False)  # fmt: skip
            break
        if not second:  # substep start
            for b in range(nl):  # sensory history (delay line), sampled at the substep start, for running lanes
                if RUN[b]:
                    e = e0 + b
                    d = DELAY[e]
                    for c in range(ncpg):
                        HIST[e, c, HPOS[e]] = YB[jdof[c], b]
                        HOLD[c, b] = HIST[e, c, (HPOS[e] - d + hl) % hl]
                    HPOS[e] = (HPOS[e] + 1) % hl
            for i in range(ny):
                for b0 in range(nl):
                    b = lane(b0)
                    YP[i, b] = YB[i, b]
            for b0 in range(nl):
                b = lane(b0)
                TP[b] = TB[b]
                for r in range(4):  # stay 0 while the substep's inputs and result are finite (x * 0 is NaN for
                    ACC[r, b] = 0.0  # inf and NaN); four partial sums: four short dependency chains per lane
        # stage 1 at (t, y); stage 2 at (t + h, y + h k1)
        _loop_deriv(Y2 if second else YB, TP, h if second else 0.0, e0, nl, CMD, cl, PB, PC, npc, jdof, wmap, tremor,
                    MODS, HOLD, DELAY, F, JD, not second, UB, LAYB, OB, WS, BAD, MV, CONSTC, True)  # fmt: skip
        for b0 in range(nl):
            b = lane(b0)
            ACC[0, b] += BAD[b]
        if not second:  # k1 = W^-1 f(t, y) (body rows), f (neural rows); Y2 = y + h k1
            ros2_solve_lanes(F, K1, JD, PB, h, nl, ny)  # (the neural rows are explicit: k1 = f)
            for i in range(ny):
                for b0 in range(nl):
                    b = lane(b0)
                    Y2[i, b] = YB[i, b] + h * K1[i, b]
            continue
        # k2 = W^-1 (f - 2 k1); y += h (3/2 k1 + 1/2 k2)
        for i in range(ny):
            for b0 in range(nl):
                b = lane(b0)
                R[i, b] = F[i, b] - 2.0 * K1[i, b]
        ros2_solve_lanes(R, Y2, JD, PB, h, nl, ny)
        for i in range(ny):
            for b0 in range(nl):
                b = lane(b0)
                yn = YB[i, b] + h * (1.5 * K1[i, b] + 0.5 * Y2[i, b])
                YB[i, b] = yn
                ACC[i & 3, b] += yn * 0.0
        for b0 in range(nl):
            b = lane(b0)
            TB[b] = TP[b] + h
        # lanes that failed now stop (status = 1 + substep); stopped lanes stay at their last finite state
        for b in range(nl):
            if RUN[b] and (ACC[0, b] + ACC[1, b]) + (ACC[2, b] + ACC[3, b]) != 0.0:
                RUN[b] = False
                STATUS[e0 + b] = 1 + s
                nstop += 1
        if nstop > 0:
            for b in range(nl):
                if not RUN[b]:
                    for i in range(ny):
                        YB[i, b] = YP[i, b]
                    TB[b] = TP[b]
    for b in range(nl):
        e = e0 + b
        for i in range(ny):
            Y[e, i] = YB[i, b]
        T[e] = TB[b]
        for i in range(16):
            U[e, i] = UB[i, b]
            FORCE[e, i] = OB[O_FORCE + i, b]
        for c in range(ncpg):
            for k in range(NLAY):
                LAY[e, c, k] = LAYB[NLAY * c + k, b]


@nb.njit(cache=True, error_model="numpy", inline="always")
def _scratch(ny, ncpg, width):
    """The scratch blocks of :func:`_loop_block` for ``width`` lanes."""
    return (
        np.empty((ny, width)),  # YB: the block's states
        np.empty((ny, width)),  # F: derivative
        np.empty((ny, width)),  # K1
        np.empty((ny, width)),  # Y2: stage-2 state, then k2
        np.empty((ny, width)),  # R
        np.empty((ny, width)),  # YP: the states at the substep start
        np.empty((16, width)),  # UB: excitations
        np.empty((NOUT, width)),  # OB: body outputs
        np.empty((32, width)),  # JD: CE-velocity Jacobians
        np.empty((NWORK, width)),  # WS: body work block
        np.empty(width),  # BAD
        np.empty((4, width)),  # ACC: finiteness accumulators of the substep
        np.empty(width, dtype=np.bool_),  # RUN: lane still running
        np.empty(width),  # TB: times
        np.empty(width),  # TP: times at the substep start
        np.empty((65, width)),  # MODS
        np.empty((max(ncpg, 1), width)),  # HOLD
        np.empty((NLAY * max(ncpg, 1), width)),  # LAYB
        np.empty((5 * max(ncpg, 1), width)),  # MV: MLR values (4 per CPG), then the sensory inputs (1 per CPG)
        np.empty(width, dtype=np.bool_),  # CONSTC: the lane's commands are constant in time
    )


@nb.njit(cache=True, error_model="numpy", inline="always")
def _check_delays(DELAY, hl):
    for e in range(DELAY.shape[0]):
        if DELAY[e] < 0 or DELAY[e] >= hl:
            return e
    return -1


@nb.njit(cache=True, error_model="numpy")
def loop_run(
    Y, T, h, nsub, CMD, PB, PC, jdof, wmap, GAIN, TONIC, TAMP, TFREQ, TPHASE, DELAY, HIST, HPOS, U, LAY, FORCE, STATUS
):
    """Advance every environment ``e`` by ``nsub`` ROS2 substeps of ``h`` seconds, in place, in blocks of LANES.

    Per env: ``Y[e]`` state, ``T[e]`` episode time (advanced), ``CMD[e]`` packed MLR commands (n_cpg, L), the
    modifier rows, ``HIST[e]`` the joint-angle ring buffer (n_cpg, L_hist) with write position ``HPOS[e]``.
    Outputs at the final state: ``U[e]`` excitations, ``LAY[e]`` layer outputs, ``FORCE[e]`` muscle forces (N).
    ``STATUS[e]`` is set to 0, or to 1 + the substep index at which the state became non-finite (the env's
    state is then left at the last finite value and not advanced further). CMD and PC must be C-contiguous.

    Returns -1, or (advancing nothing) the first env whose sensory delay is outside [0, L_hist).
    """
    bad = _check_delays(DELAY, HIST.shape[2])
    if bad >= 0:
        return bad
    n = Y.shape[0]
    S = _scratch(Y.shape[1], jdof.shape[0], LANES)
    cmd = CMD.reshape(-1)
    pc = PC.reshape(-1)
    for e0 in range(0, n, LANES):
        _loop_block(Y, T, h, nsub, cmd, CMD.shape[2], PB, pc, PC.shape[2], jdof, wmap, GAIN, TONIC, TAMP, TFREQ,
                    TPHASE, DELAY, HIST, HPOS, U, LAY, FORCE, STATUS, e0, min(LANES, n - e0), S)  # fmt: skip
    return -1


@nb.njit(cache=True, error_model="numpy")
def loop_run1(
    Y, T, h, nsub, CMD, PB, PC, jdof, wmap, GAIN, TONIC, TAMP, TFREQ, TPHASE, DELAY, HIST, HPOS, U, LAY, FORCE, STATUS
):
    """:func:`loop_run` one environment at a time (the lane count is the constant 1: scalar code, the faster
    choice for a single environment; bit-identical results)."""
    bad = _check_delays(DELAY, HIST.shape[2])
    if bad >= 0:
        return bad
    S = _scratch(Y.shape[1], jdof.shape[0], 1)
    cmd = CMD.reshape(-1)
    pc = PC.reshape(-1)
    for e in range(Y.shape[0]):
        _loop_block(Y, T, h, nsub, cmd, CMD.shape[2], PB, pc, PC.shape[2], jdof, wmap, GAIN, TONIC, TAMP, TFREQ,
                    TPHASE, DELAY, HIST, HPOS, U, LAY, FORCE, STATUS, e, 1, S)  # fmt: skip
    return -1


@nb.njit(cache=True)
def write_commands(buf, command, cols):
    """``buf[e, c, cols[k]] = command[e, c, k]``: constant physical commands (n, n_cpg, 4) into packed commands."""
    for e in range(command.shape[0]):
        for c in range(command.shape[1]):
            for k in range(cols.shape[0]):
                buf[e, c, cols[k]] = command[e, c, k]
