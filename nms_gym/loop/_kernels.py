"""Compiled closed loop: CPGs → motoneurons → muscles → joint angles → sensory neurons → CPGs.

The combined state of one environment is ``y = [x_body (nx) | CPG 0 (4) | CPG 1 (4) | ...]``. Neural and body
states advance together in one fixed-step ROS2 scheme (see :mod:`nms_gym.body.integrate`): the body's ROS2 stage
(:func:`nms_gym.body.interface.body_ros2_stage`) treats the neural rows as explicit. The kernels are written over
the body interface (:mod:`nms_gym.body.interface`) — they take a body *handle* and call the body model registered
for its type, so the loop is compiled once per body model and never edited for a new one — and over the neural
kernels of :mod:`nms_gym.neural.cpg`.

Environments are advanced in blocks of ``LANES``: a block's states are copied into a structure-of-arrays block
(one row per state entry, one column, "lane", per environment), every stage of the model is a loop over the
lanes (vectorised by LLVM), and the block is copied back after the last substep. :func:`loop_run` does this for
any number of environments; :func:`loop_run1` runs the same implementation one environment at a time with the
lane count fixed to 1, which compiles to scalar code (faster for a single environment). Both give bit-identical
results.

Arrays cross the kernels as named structures (each field's shape in its class): :class:`LoopState` (per-environment
state and outputs), :class:`Network` (the CPG network), :class:`~nms_gym.loop.modifiers.LoopModifiers` (the
impairments' per-environment signals) — :class:`~nms_gym._structs.KernelStruct` s, one pointer each across the
Python boundary — and, inside, the named tuples :class:`_Scratch` (the block's work arrays) and :class:`_Net`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np
from numba.experimental import structref

from .._borrow import borrow
from .._structs import KernelStruct, StructType, declare_struct
from .._vmath import lane, vsincos
from ..body.interface import body_borrowed, body_eval, body_eval1, body_ros2_stage, body_sizes
from ..neural.cpg import (
    N_CPG_STATES,
    kick_currents,
    logistic,
    mlr_constant,
    mlr_values,
    mn_output_ext,
    pf_output,
    rg_rates,
    sn_output,
)
from ..neural.params import P_SN_ALPHA_E, P_SN_ALPHA_F, P_SN_THETA_E, P_SN_THETA_F

LANES = 64  # environments per block in loop_run (the body's work block is then nwork * 64 * 8 bytes)
NLAY = 6  # recorded layer outputs per CPG, in this order:
L_PF_F, L_PF_E, L_MN_F, L_MN_E, L_SN_F, L_SN_E = range(NLAY)
# modifier block rows (per lane): MN gain (nu) | tonic excitation (nu) | tremor amplitude (nu) | tremor phase (nu)
# | tremor frequency (1)
MOD_GAIN, MOD_TONIC, MOD_TAMP, MOD_TPHASE = 0, 1, 2, 3  # row = kind * nu + muscle
NSENS = 1  # sensory inputs per CPG (its joint angle)
NMLR = 4  # MLR values per CPG: i_inj, σs, α_MLR, θ_MLR


@structref.register
class LoopStateType(StructType):
    """numba type of :class:`LoopState`."""


@declare_struct(LoopStateType)
class LoopState(KernelStruct):
    """Mutable per-environment state of ``n`` closed loops (a :class:`~nms_gym._structs.KernelStruct`: the fields are
    never rebound, kernels write in place).

    Attributes:
        y: (n, ny) combined state [body (nx) | CPG 0 (4) | CPG 1 (4) | ...].
        t: (n,) time since the loop was reset (s).
        hist: (n, n_cpg, HIST_LEN) joint-angle delay line (rad), a ring buffer.
        hpos: (n,) int64 write position of the delay line.
        u: (n, nu) excitations at the current state (normalised).
        layers: (n, n_cpg, NLAY) PF_F, PF_E, MN_F, MN_E, SN_F, SN_E at the current state.
        forces: (n, nu) actuator (muscle) forces at the current state (N).
        status: (n,) int64: 0 = ok, else 1 + the failing substep of the last advance.
        load: (n, n_cpg) each CPG's foot load at the last full body evaluation (body weights; 0 without a load
            sensor).
        lhist: (n, n_cpg, HIST_LEN) foot-load delay line (body weights), a ring buffer sampled at the substep starts
            with the joint-angle line (same write position ``hpos``).
    """

    _fields = ("y", "t", "hist", "hpos", "u", "layers", "forces", "status", "load", "lhist")


@structref.register
class NetworkType(StructType):
    """numba type of :class:`Network`."""


@declare_struct(NetworkType)
class Network(KernelStruct):
    """The CPG network as arrays (a :class:`~nms_gym._structs.KernelStruct`).

    Attributes:
        pc: (n_cpg * 2 * N_PARAMS,) packed CPG parameters, flat over (CPG, side, parameter); side 0 drives the
            flexor motoneuron and sensory neuron, side 1 the extensor's.
        n_params: (1,) int64, N_PARAMS (the stride of a side in ``pc``).
        jdof: (n_cpg,) int64 state row of the joint angle each CPG's sensory neurons read.
        wmap: (n_cpg, 2, nu) weight of MN_F (index 0) and MN_E (index 1) of each CPG on each excitation.
        syn_src: (n_syn,) int64 coupling synapses' presynaptic state row, relative to the first CPG row
            (``N_CPG_STATES c + 2 side``: that neuron's V).
        syn_dst: (n_syn,) int64 postsynaptic neuron, ``2 c + side`` (side 0 = F, 1 = E).
        syn_wk: (n_syn, 2) weight (current units) and slope k (V units): current ``w σ(V_src / k)``.
        load_row: (n_cpg,) int64 body output row each CPG's load sensor reads (−1: none).
        load_w: (n_cpg, 4) load weights into MN_F, MN_E (drive), RG_F, RG_E (current) per unit load.
        load_scale: (1,) factor from the output row to the load (1 / body weight, N^-1).
        load_delay: (1,) the load sensors' delay in substeps, >= 1 (0 when no CPG has a load sensor); a fractional
            delay is read by linear interpolation between the delay line's samples.
    """

    _fields = ("pc", "n_params", "jdof", "wmap", "syn_src", "syn_dst", "syn_wk", "load_row", "load_w", "load_scale",
               "load_delay")  # fmt: skip

    @classmethod
    def uncoupled(cls, pc: np.ndarray, n_params: int, jdof: np.ndarray, wmap: np.ndarray) -> Network:
        """A network of independent CPGs: no coupling synapses and no load sensors."""
        n_cpg = int(np.asarray(jdof).shape[0])
        return cls(np.ascontiguousarray(pc, dtype=np.float64), np.array([n_params], dtype=np.int64),
                   np.ascontiguousarray(jdof, dtype=np.int64), np.ascontiguousarray(wmap, dtype=np.float64),
                   np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, 2)),
                   np.full(n_cpg, -1, dtype=np.int64), np.zeros((n_cpg, 4)), np.ones(1),
                   np.zeros(1))  # fmt: skip


class _Net(NamedTuple):
    """The network's arrays inside a block (borrowed views, :class:`Network`'s fields)."""

    pc: np.ndarray
    n_params: np.ndarray
    jdof: np.ndarray
    wmap: np.ndarray
    syn_src: np.ndarray
    syn_dst: np.ndarray
    syn_wk: np.ndarray
    load_row: np.ndarray
    load_w: np.ndarray
    load_scale: np.ndarray
    load_delay: np.ndarray


class _Scratch(NamedTuple):
    """The work arrays of one block of ``width`` lanes (rows × lanes)."""

    yb: np.ndarray  # (ny, ·) the block's states
    f: np.ndarray  # (ny, ·) derivative
    k1: np.ndarray  # (ny, ·) ROS2 k1
    y2: np.ndarray  # (ny, ·) stage-2 state, then k2
    r: np.ndarray  # (ny, ·) ROS2 right-hand side
    yp: np.ndarray  # (ny, ·) the states at the substep start
    ub: np.ndarray  # (nu, ·) excitations
    ob: np.ndarray  # (nout, ·) body outputs
    jd: np.ndarray  # (njd, ·) body Jacobian data for W
    ws: np.ndarray  # (nwork, ·) body work block
    bad: np.ndarray  # (·,) body input finiteness (0 or NaN)
    acc: np.ndarray  # (4, ·) finiteness sums of the substep
    run: np.ndarray  # (·,) bool, lane still running
    tb: np.ndarray  # (·,) times
    tp: np.ndarray  # (·,) times at the substep start
    mods: np.ndarray  # (4 nu + 1, ·) modifier rows (MOD_*)
    hold: np.ndarray  # (n_cpg, ·) delayed joint angles
    layb: np.ndarray  # (NLAY n_cpg, ·) layer outputs
    mv: np.ndarray  # ((NMLR + NSENS) n_cpg, ·) MLR values, then the sensory inputs
    constc: np.ndarray  # (·,) bool, the lane's commands are constant in time
    isyn: np.ndarray  # (2 n_cpg, ·) synaptic currents into RG_F, RG_E of each CPG
    loadb: np.ndarray  # (n_cpg, ·) loads at the last full evaluation (body weights)
    loadd: np.ndarray  # (n_cpg, ·) the delayed loads the load sensors read at this evaluation
    aidg: np.ndarray  # (·,) the lanes' aid gains (LoopModifiers.aid_gain)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _scratch(body, ny, ncpg, width):
    """The owned scratch arrays of :func:`_block` for ``width`` lanes."""
    sz = body_sizes(body)
    nu = sz.nu
    nc = max(ncpg, 1)
    return _Scratch(np.empty((ny, width)), np.empty((ny, width)), np.empty((ny, width)), np.empty((ny, width)),
                    np.empty((ny, width)), np.empty((ny, width)), np.empty((nu, width)), np.empty((sz.nout, width)),
                    np.empty((sz.njd, width)), np.empty((sz.nwork, width)), np.empty(width), np.empty((4, width)),
                    np.empty(width, dtype=np.bool_), np.empty(width), np.empty(width), np.empty((4 * nu + 1, width)),
                    np.empty((nc, width)), np.empty((NLAY * nc, width)), np.empty(((NMLR + NSENS) * nc, width)),
                    np.empty(width, dtype=np.bool_), np.zeros((2 * nc, width)), np.zeros((nc, width)),
                    np.zeros((nc, width)), np.ones(width))  # fmt: skip


@nb.njit(cache=True, error_model="numpy", inline="always")
def _borrowed(S):
    """Views of the scratch arrays that hold no reference (:mod:`nms_gym._borrow`): their owner, the scratch tuple,
    must stay alive in the caller for as long as they are used."""
    return _Scratch(borrow(S.yb), borrow(S.f), borrow(S.k1), borrow(S.y2), borrow(S.r), borrow(S.yp), borrow(S.ub),
                    borrow(S.ob), borrow(S.jd), borrow(S.ws), borrow(S.bad), borrow(S.acc), borrow(S.run),
                    borrow(S.tb), borrow(S.tp), borrow(S.mods), borrow(S.hold), borrow(S.layb), borrow(S.mv),
                    borrow(S.constc), borrow(S.isyn), borrow(S.loadb),
                    borrow(S.loadd), borrow(S.aidg))  # fmt: skip


@nb.njit(cache=True, error_model="numpy", inline="always")
def _mlr_into(MV, c, b, t, CMD, o):
    """Rows ``NMLR c .. NMLR c + 3`` of lane ``b`` of ``MV`` = (i_inj, σs, α_MLR, θ_MLR) of the packed command at
    ``CMD[o:]`` at time ``t``."""
    r = NMLR * c
    MV[r, b], MV[r + 1, b], MV[r + 2, b], MV[r + 3, b] = mlr_values(t, CMD, o)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _cpg_layers(c, S, YS, TS, tshift, nl, nx, ncpg, net, coupled):
    """CPG ``c`` of lanes ``0 .. nl-1``: its sensory neurons (from the joint angle in ``S.mv``), pattern formation and
    motoneurons into the layer outputs ``S.layb`` (rows ``NLAY c + k``), and its rhythm generator's derivative into
    ``S.f`` (start kick, foot load and, when ``coupled``, the coupling synapses' currents ``S.isyn``)."""
    pc = net.pc
    npc = net.n_params[0]
    MV = S.mv
    LAYB = S.layb
    DY = S.f
    of = 2 * c * npc
    oe = of + npc
    sn_af = pc[of + P_SN_ALPHA_F]
    sn_tf = pc[of + P_SN_THETA_F]
    sn_ae = pc[oe + P_SN_ALPHA_E]
    sn_te = pc[oe + P_SN_THETA_E]
    y0 = nx + N_CPG_STATES * c
    lay = NLAY * c
    r = NMLR * c
    lw_mf = net.load_w[c, 0]
    lw_me = net.load_w[c, 1]
    lw_rf = net.load_w[c, 2]
    lw_re = net.load_w[c, 3]
    for b0 in range(nl):
        b = lane(b0)
        t = TS[b] + tshift
        phi = MV[NMLR * ncpg + c, b]
        sn_f = sn_output(phi, sn_af, sn_tf)
        sn_e = sn_output(phi, sn_ae, sn_te)
        alpha = MV[r + 2, b]
        theta = MV[r + 3, b]
        v_f = YS[y0, b]
        v_e = YS[y0 + 2, b]
        pf_f = pf_output(v_f, alpha, theta, pc, of)
        pf_e = pf_output(v_e, alpha, theta, pc, oe)
        ld = S.loadd[c, b]
        mn_f = mn_output_ext(pf_f, sn_f, lw_mf * ld, pc, of)
        mn_e = mn_output_ext(pf_e, sn_e, lw_me * ld, pc, oe)
        LAYB[lay + L_PF_F, b] = pf_f
        LAYB[lay + L_PF_E, b] = pf_e
        LAYB[lay + L_MN_F, b] = mn_f
        LAYB[lay + L_MN_E, b] = mn_e
        LAYB[lay + L_SN_F, b] = sn_f
        LAYB[lay + L_SN_E, b] = sn_e
        i_f, i_e = kick_currents(t, MV[r, b], pc, of)
        i_f += lw_rf * ld
        i_e += lw_re * ld
        if coupled:
            i_f += S.isyn[2 * c, b]
            i_e += S.isyn[2 * c + 1, b]
        DY[y0, b], DY[y0 + 1, b], DY[y0 + 2, b], DY[y0 + 3, b] = rg_rates(
            v_f, YS[y0 + 1, b], v_e, YS[y0 + 3, b], i_f, i_e, MV[r + 1, b], pc, of
        )


@nb.njit(cache=True, error_model="numpy", inline="always")
def _modified_excitations(S, TS, tshift, nl, nu, tremor):
    """The excitations ``S.ub`` of lanes ``0 .. nl-1`` through the modifiers (impairments: MN gain, tonic drive,
    tremor when ``tremor``), then clipped to [0, 1]."""
    UB = S.ub
    MODS = S.mods
    rf = 4 * nu  # the tremor frequency row
    for i in range(nu):
        for b0 in range(nl):
            b = lane(b0)
            v = MODS[MOD_GAIN * nu + i, b] * UB[i, b] + MODS[MOD_TONIC * nu + i, b]
            if tremor:
                amp = MODS[MOD_TAMP * nu + i, b]
                s, _ = vsincos(2.0 * math.pi * MODS[rf, b] * (TS[b] + tshift) + MODS[MOD_TPHASE * nu + i, b])
                v = (v + amp * s) if amp != 0.0 else v
            UB[i, b] = min(max(v, 0.0), 1.0)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _deriv(body, nx, nu, S, YS, TS, tshift, e0, nl, CMD, cl, net, tremor, DELAY, want_jd, full):
    """Derivative ``S.f`` of the combined states ``YS`` (``nx`` body rows, ``nu`` excitations) of lanes
    ``0 .. nl-1`` (environments ``e0 ..``) at times ``TS + tshift``; also fills their excitations ``S.ub``, layer
    outputs ``S.layb`` (row ``NLAY c + k``) and body outputs ``S.ob``. ``S.bad``: NaN where a lane's body input was
    non-finite.

    ``CMD``: the packed MLR commands, flat (env, CPG, ``cl`` entries). ``tremor``: whether any lane has a tremor
    amplitude. ``S.hold`` (n_cpg, lanes): the delayed joint angles, read by the sensory neurons of lanes whose
    ``DELAY`` is positive (the others read the joint angle in the state). ``full`` False (the outputs at the final
    state): excitations, layer outputs and the body's actuator outputs only; the body rows of ``S.f`` are not written.
    """
    jdof = net.jdof
    wmap = net.wmap
    syn_src = net.syn_src
    syn_dst = net.syn_dst
    syn_wk = net.syn_wk
    load_row = net.load_row
    ncpg = jdof.shape[0]
    nsyn = syn_src.shape[0]
    ISYN = S.isyn
    LOADB = S.loadb
    MV = S.mv
    DY = S.f
    UB = S.ub
    LAYB = S.layb
    # MLR commands: per lane, scalar (step schedules are lookups); constant commands were evaluated at the block
    # start (S.constc)
    for b in range(nl):
        if not S.constc[b]:
            t = TS[b] + tshift
            for c in range(ncpg):
                _mlr_into(MV, c, b, t, CMD, ((e0 + b) * ncpg + c) * cl)
    # sensory inputs: the delayed joint angle where a lane has a delay
    for c in range(ncpg):
        jc = jdof[c]
        for b0 in range(nl):
            b = lane(b0)
            MV[NMLR * ncpg + c, b] = S.hold[c, b] if DELAY[e0 + b] > 0 else YS[jc, b]
    for i in range(nu):
        for b0 in range(nl):
            UB[i, lane(b0)] = 0.0
    # coupling synapses between rhythm generators: w σ(V_src / k) into the target half-centre
    if nsyn > 0:
        for r in range(2 * ncpg):
            for b0 in range(nl):
                ISYN[r, lane(b0)] = 0.0
        for k in range(nsyn):
            row = nx + syn_src[k]
            d = syn_dst[k]
            w = syn_wk[k, 0]
            kinv = 1.0 / syn_wk[k, 1]
            for b0 in range(nl):
                b = lane(b0)
                ISYN[d, b] += w * logistic(YS[row, b] * kinv)
    for c in range(ncpg):
        _cpg_layers(c, S, YS, TS, tshift, nl, nx, ncpg, net, nsyn > 0)
        lay = NLAY * c
        for i in range(nu):
            wf = wmap[c, 0, i]
            we = wmap[c, 1, i]
            if wf != 0.0 or we != 0.0:
                for b0 in range(nl):
                    b = lane(b0)
                    UB[i, b] += wf * LAYB[lay + L_MN_F, b] + we * LAYB[lay + L_MN_E, b]
    _modified_excitations(S, TS, tshift, nl, nu, tremor)
    if nl == 1:
        body_eval1(body, YS, UB, UB, False, S.aidg, S.ob, S.jd, want_jd, S.ws, S.bad, full)
    else:
        body_eval(body, YS, UB, UB, False, S.aidg, S.ob, S.jd, want_jd, S.ws, S.bad, nl, full)
    if not full:
        return
    scale = net.load_scale[0]
    for c in range(ncpg):  # the load sensors read this evaluation's outputs (the next evaluation uses them)
        row = load_row[c]
        if row >= 0:
            for b0 in range(nl):
                b = lane(b0)
                LOADB[c, b] = S.ob[row, b] * scale
    for i in range(nx):
        for b0 in range(nl):
            b = lane(b0)
            DY[i, b] = S.ob[i, b]


@nb.njit(cache=True, error_model="numpy", inline="always")
def _enter_block(st, mods, S, CMD, cl, e0, nl, nu, ncpg):
    """Copy environments ``e0 .. e0+nl-1`` into the block's lanes: states, times, modifiers, aid gains, loads, the
    delayed joint angles as of now (also used when nsub = 0), and each lane's commands where they are constant.
    Returns whether any lane has a tremor amplitude."""
    Y = st.y
    HIST = st.hist
    HPOS = st.hpos
    YB = S.yb
    MODS = S.mods
    TAMP = mods.tremor_amp
    ny = Y.shape[1]
    hl = HIST.shape[2]
    tremor = False
    for b in range(nl):
        e = e0 + b
        for i in range(ny):
            YB[i, b] = Y[e, i]
        S.tb[b] = st.t[e]
        S.run[b] = True
        st.status[e] = 0
        for i in range(nu):
            MODS[MOD_GAIN * nu + i, b] = mods.mn_gain[e, i]
            MODS[MOD_TONIC * nu + i, b] = mods.u_tonic[e, i]
            MODS[MOD_TAMP * nu + i, b] = TAMP[e, i]
            MODS[MOD_TPHASE * nu + i, b] = mods.tremor_phase[e, i]
            tremor = tremor or TAMP[e, i] != 0.0
        MODS[4 * nu, b] = mods.tremor_freq[e]
        S.aidg[b] = mods.aid_gain[e]
        for c in range(ncpg):
            S.loadb[c, b] = st.load[e, c]
        d = mods.sensor_delay[e]
        for c in range(ncpg):
            S.hold[c, b] = HIST[e, c, (HPOS[e] - d + hl) % hl]
        const = True
        for c in range(ncpg):
            const = const and mlr_constant(CMD, (e * ncpg + c) * cl)
        S.constc[b] = const
        if const:  # the same values at every time
            for c in range(ncpg):
                _mlr_into(S.mv, c, b, 0.0, CMD, (e * ncpg + c) * cl)
    return tremor


@nb.njit(cache=True, error_model="numpy", inline="always")
def _delayed_loads(S, LH, HPOS, e0, nl, ncpg, back, fr):
    """``S.loadd``: each lane's foot loads delayed by ``back + fr`` substeps, ``(1 − fr)`` × the sample written
    ``back`` substeps before the history's write position + ``fr`` × the one before it."""
    hl = LH.shape[2]
    for b in range(nl):
        e = e0 + b
        for c in range(ncpg):
            i1 = (HPOS[e] - back + hl) % hl
            S.loadd[c, b] = (1.0 - fr) * LH[e, c, i1] + fr * LH[e, c, (i1 - 1 + hl) % hl]


@nb.njit(cache=True, error_model="numpy", inline="always")
def _leave_block(st, S, e0, nl, nu, ncpg, o_force):
    """Copy the block's lanes back into environments ``e0 .. e0+nl-1``: states, times, excitations, muscle forces,
    loads and layer outputs."""
    Y = st.y
    ny = Y.shape[1]
    for b in range(nl):
        e = e0 + b
        for i in range(ny):
            Y[e, i] = S.yb[i, b]
        st.t[e] = S.tb[b]
        for i in range(nu):
            st.u[e, i] = S.ub[i, b]
            st.forces[e, i] = S.ob[o_force + i, b]
        for c in range(ncpg):
            st.load[e, c] = S.loadb[c, b]
            for k in range(NLAY):
                st.layers[e, c, k] = S.layb[NLAY * c + k, b]


@nb.njit(cache=True, error_model="numpy", inline="always")
def _substep_start(S, HIST, HPOS, DELAY, jdof, e0, nl, ny):
    """A substep's start: the sensory history (delay line) sampled for running lanes and the delayed angles read from
    it; the state and time kept (``S.yp``, ``S.tp``: a failed substep returns to them); the failure sums zeroed."""
    hl = HIST.shape[2]
    YB = S.yb
    for b in range(nl):
        if S.run[b]:
            e = e0 + b
            d = DELAY[e]
            for c in range(jdof.shape[0]):
                HIST[e, c, HPOS[e]] = YB[jdof[c], b]
                S.hold[c, b] = HIST[e, c, (HPOS[e] - d + hl) % hl]
            HPOS[e] = (HPOS[e] + 1) % hl
    for i in range(ny):
        for b0 in range(nl):
            b = lane(b0)
            S.yp[i, b] = YB[i, b]
    for b0 in range(nl):
        b = lane(b0)
        S.tp[b] = S.tb[b]
        for r in range(4):  # stay 0 while the substep's inputs and result are finite (x * 0 is NaN for inf and
            S.acc[r, b] = 0.0  # NaN); four partial sums: four short dependency chains per lane


@nb.njit(cache=True, error_model="numpy", inline="always")
def _block(body_owned, st, CMD_OWNED, cl, net_owned, mods, h, nsub, e0, nl, owned):
    """Advance environments ``e0 .. e0+nl-1`` by ``nsub`` substeps (see :func:`loop_run`); ``owned``: the block's
    scratch (:func:`_scratch`), which the caller keeps alive for the whole call."""
    # borrowed views (no reference counting in the inlined model evaluations); their owners (the scratch and the
    # arguments) stay alive in the caller for the whole block
    S = _borrowed(owned)
    body = body_borrowed(body_owned)
    net = _Net(borrow(net_owned.pc), borrow(net_owned.n_params), borrow(net_owned.jdof), borrow(net_owned.wmap),
               borrow(net_owned.syn_src), borrow(net_owned.syn_dst), borrow(net_owned.syn_wk),
               borrow(net_owned.load_row), borrow(net_owned.load_w), borrow(net_owned.load_scale),
               borrow(net_owned.load_delay))  # fmt: skip
    CMD = borrow(CMD_OWNED)
    sz = body_sizes(body)
    nx = sz.nx
    nu = sz.nu
    HIST = st.hist  # (the structures' fields read once into locals: a field access is a load and a reference count)
    HPOS = st.hpos
    STATUS = st.status
    LH = st.lhist
    dlf = net.load_delay[0]
    dl = int(math.floor(dlf))  # noqa: RUF046 (an int for numba) whole substeps of the delay; the fraction f:
    fr = dlf - dl  # the delayed value is (1 - f) x sample(n - dl) + f x sample(n - dl - 1)
    DELAY = borrow(mods.sensor_delay)
    jdof = net.jdof
    YB = S.yb
    ny = YB.shape[0]
    ncpg = jdof.shape[0]
    hl = HIST.shape[2]
    tremor = _enter_block(st, mods, S, CMD, cl, e0, nl, nu, ncpg)
    # Evaluations 2s and 2s + 1 are the two ROS2 stages of substep s; evaluation 2 nsub gives the outputs at the
    # final state (its derivative is discarded). Two call sites of the inlined derivative, each with constant flags
    # (one call site with run-time flags compiled no faster and ran 10-40 % slower, measured).
    nstop = 0
    last = 2 * nsub
    for k in range(last + 1):
        s = k // 2
        stage = k % 2
        if k == last:
            if dl > 0:  # the loads at t_end - delay (the substep sample written dl substeps ago)
                _delayed_loads(S, LH, HPOS, e0, nl, ncpg, dl, fr)
            _deriv(body, nx, nu, S, YB, S.tb, 0.0, e0, nl, CMD, cl, net, tremor, DELAY, False, False)
            break
        if stage == 0:
            _substep_start(S, HIST, HPOS, DELAY, jdof, e0, nl, ny)
        if dl > 0:  # the loads at (stage time - delay): samples dl - stage substeps back, so that the two stages
            _delayed_loads(S, LH, HPOS, e0, nl, ncpg, dl + 1 - stage, fr)  # see it at their own times
        # stage 0 at (t, y); stage 1 at (t + h, y + h k1)
        _deriv(body, nx, nu, S, S.y2 if stage == 1 else YB, S.tp, h if stage == 1 else 0.0, e0, nl, CMD, cl, net,
               tremor, DELAY, stage == 0, True)  # fmt: skip
        if stage == 0 and dl > 0:  # this substep's load sample: stage 0 evaluated the loads at (t, y) itself
            for b in range(nl):
                if S.run[b]:
                    e = e0 + b
                    for c in range(ncpg):
                        LH[e, c, (HPOS[e] - 1 + hl) % hl] = S.loadb[c, b]
        for b0 in range(nl):
            b = lane(b0)
            S.acc[0, b] += S.bad[b]
        body_ros2_stage(body, stage, YB, S.f, S.k1, S.y2, S.r, S.jd, h, nl, ny, S.acc)
        if stage == 0:
            continue
        for b0 in range(nl):
            b = lane(b0)
            S.tb[b] = S.tp[b] + h
        # lanes that failed now stop (status = 1 + substep); stopped lanes stay at their last finite state
        for b in range(nl):
            if S.run[b] and (S.acc[0, b] + S.acc[1, b]) + (S.acc[2, b] + S.acc[3, b]) != 0.0:
                S.run[b] = False
                STATUS[e0 + b] = 1 + s
                nstop += 1
        if nstop > 0:
            for b in range(nl):
                if not S.run[b]:
                    for i in range(ny):
                        YB[i, b] = S.yp[i, b]
                    S.tb[b] = S.tp[b]
    _leave_block(st, S, e0, nl, nu, ncpg, sz.o_force)


@nb.njit(cache=True, error_model="numpy", inline="always")
def _check_delays(DELAY, hl):
    for e in range(DELAY.shape[0]):
        if DELAY[e] < 0 or DELAY[e] >= hl:
            return e
    return -1


@nb.njit(cache=True, error_model="numpy")
def loop_run(body, st, CMD, net, mods, h, nsub):
    """Advance every environment ``e`` by ``nsub`` ROS2 substeps of ``h`` seconds, in place, in blocks of LANES.

    Args:
        body: the body handle (:mod:`nms_gym.body.interface`).
        st: the :class:`LoopState` of the n environments; ``st.t`` is advanced, and the outputs (``u``, ``layers``,
            ``forces``) are those at the final state. ``st.status[e]`` is set to 0, or to 1 + the substep index at
            which the state became non-finite (the env's state is then left at the last finite value and not
            advanced further).
        CMD: (n, n_cpg, L) packed MLR commands, C-contiguous.
        net: the :class:`Network` (C-contiguous arrays).
        mods: the :class:`~nms_gym.loop.modifiers.LoopModifiers`.
        h: substep (s).
        nsub: number of substeps (0: only the outputs at the current state are computed).

    Returns -1, or (advancing nothing) the first env whose sensory delay is outside [0, HIST_LEN).

    (:meth:`ClosedLoop.advance` calls :func:`loop_run_rows` over all rows instead, one compiled kernel less; this
    stays for :func:`~nms_gym.loop.closed_loop.loop_kernels` and does not call the cached ``loop_run_rows``, whose
    cache must not learn a body type from outside the package, :func:`nms_gym._structs.kernel_for`.)
    """
    bad = _check_delays(mods.sensor_delay, st.hist.shape[2])
    if bad >= 0:
        return bad
    n = st.y.shape[0]
    S = _scratch(body, st.y.shape[1], net.jdof.shape[0], LANES)
    cmd = CMD.reshape(-1)
    for e0 in range(0, n, LANES):
        _block(body, st, cmd, CMD.shape[2], net, mods, h, nsub, e0, min(LANES, n - e0), S)
    return -1


@nb.njit(cache=True, error_model="numpy", nogil=True)
def loop_run_rows(body, st, CMD, net, mods, h, nsub, first, stop):
    """:func:`loop_run` on environments ``first .. stop - 1`` only (blocks of LANES from ``first``), without the
    GIL: threads may advance disjoint row ranges of one state at once (:meth:`ClosedLoop.advance`); each call has
    scratch of its own and writes only its rows, so the results are bit-identical to one call over all rows when
    ``first`` is a multiple of LANES."""
    bad = _check_delays(mods.sensor_delay, st.hist.shape[2])
    if bad >= 0:
        return bad
    y = st.y
    S = _scratch(body, y.shape[1], net.jdof.shape[0], LANES)
    cmd = CMD.reshape(-1)
    for e0 in range(first, stop, LANES):
        _block(body, st, cmd, CMD.shape[2], net, mods, h, nsub, e0, min(LANES, stop - e0), S)
    return -1


@nb.njit(cache=True, error_model="numpy")
def loop_run1(body, st, CMD, net, mods, h, nsub):
    """:func:`loop_run` one environment at a time (the lane count is the constant 1: scalar code, the faster
    choice for a single environment; bit-identical results)."""
    bad = _check_delays(mods.sensor_delay, st.hist.shape[2])
    if bad >= 0:
        return bad
    S = _scratch(body, st.y.shape[1], net.jdof.shape[0], 1)
    cmd = CMD.reshape(-1)
    for e in range(st.y.shape[0]):
        _block(body, st, cmd, CMD.shape[2], net, mods, h, nsub, e, 1, S)
    return -1
