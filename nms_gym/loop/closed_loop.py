"""The closed loop as an object: compiles a :class:`LoopConfig` into arrays and advances batches of states."""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .._limits import check_recording
from .._structs import kernel_for
from ..body import Gait2de, Gait2deParams, layout
from ..body.aid import AidParams
from ..body.kernels import O_GRF
from ..neural import MLRCommand
from ..neural.command import N_COMMAND, neutral_command, write_packed
from ..neural.cpg import N_CPG_STATES
from ..neural.params import C_HEADER, N_PARAMS
from . import _kernels as K
from ._kernels import L_MN_E, L_MN_F, L_PF_E, L_PF_F, L_SN_E, L_SN_F, NLAY, LoopState, Network
from .config import HIST_LEN, LoopConfig
from .modifiers import LoopModifiers

__all__ = [
    "HIST_LEN",
    "L_MN_E",
    "L_MN_F",
    "L_PF_E",
    "L_PF_F",
    "L_SN_E",
    "L_SN_F",
    "NLAY",
    "ClosedLoop",
    "LoopDiverged",
    "LoopState",
    "LoopTrace",
    "Network",
    "loop_kernels",
]


_STANDING_TRUNK = (0.0, 0.9538, 0.0)  # m, m, rad: upright, feet on the ground (Gait2de.initial_state's default)
_GRF_FY = {"R": 1, "L": 4}  # the vertical force's row in gait2de's GRF output (layout.GRF_NAMES)


def loop_kernels(handle_type: type) -> tuple:
    """The compiled closed-loop kernels ``(loop_run, loop_run1)`` (:mod:`nms_gym.loop._kernels`) for bodies whose
    handles are of ``handle_type`` (the package's cached ones, or uncached copies for a body model defined outside
    the package: :func:`nms_gym._structs.kernel_for`)."""
    return kernel_for(K.loop_run, handle_type), kernel_for(K.loop_run1, handle_type)


PARALLEL_MIN_ROWS = 2 * K.LANES
"""Rows from which :meth:`ClosedLoop.advance` splits a batch over its threads (:attr:`ClosedLoop.threads`): fewer
are one or two blocks of LANES rows, not worth a thread each."""


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity; ``os.cpu_count()`` where that is not known)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class LoopDiverged(RuntimeError):
    """The closed-loop state became non-finite (``time`` in s, ``env`` index)."""

    def __init__(self, message: str, time: float, env: int):
        super().__init__(message)
        self.time = time
        self.env = env


class ClosedLoop:
    """CPGs and a body in one fixed-step integrator.

    Args:
        config: the network table (default: the seed paper's hip swing, ``nms_gym/loop/hip_swing.toml``).
        body_params: gait2de parameters (default: the original); impairments pass scaled ones.
        aid: the equilibrium aid on the body's trunk (:class:`~nms_gym.body.aid.AidParams`; free trunk only), or
            None (default: the network file's ``[aid]`` table, if any; else no aid).

    Attributes:
        body: the :class:`~nms_gym.body.Gait2de` model (its ``handle`` is what the compiled loop takes).
        network: the CPG network as arrays (:class:`Network`).
        n_cpg: number of CPGs; ``nx``: body state rows; ``ny``: combined state rows.
        neutral: (n_cpg, N_COMMAND) each CPG's neutral physical command (its own σs; i_inj 0, α_MLR 1, θ_MLR 0).
        threads: how many threads :meth:`advance` splits a batch of at least :data:`PARALLEL_MIN_ROWS` rows over
            (default: every core the process may use, :func:`available_cores`; 1 = the calling thread only). The
            results do not depend on it (bit for bit).
    """

    def __init__(self, config: LoopConfig | None = None, body_params: Gait2deParams | None = None,
                 aid: AidParams | None = None):  # fmt: skip
        self.config = LoopConfig.hip_swing() if config is None else config
        aid = self.config.aid if aid is None else aid
        if self.config.fiber_compression:
            base = Gait2deParams.default() if body_params is None else body_params
            body_params = base.override({"muscle.fiber_compression": True})
        self.body = Gait2de(body_params, fixed_trunk=self.config.fixed_trunk, ground_contact=self.config.ground_contact,
                            aid=aid)  # fmt: skip
        self.n_cpg = len(self.config.cpgs)
        self.nx = layout.NSTATES
        self.ny = self.nx + N_CPG_STATES * self.n_cpg
        self.h = self.config.substep
        jdof = np.array([layout.dof_index(c.joint) for c in self.config.cpgs], dtype=np.int64)
        wmap = np.zeros((self.n_cpg, 2, layout.NMUS))
        self.side_params = []
        pc = []
        for i, c in enumerate(self.config.cpgs):
            for m in c.flexors:
                wmap[i, 0, layout.muscle_index(m)] = 1.0
            for m in c.extensors:
                wmap[i, 1, layout.muscle_index(m)] = 1.0
            pf, pe = c.side_params()
            self.side_params.append((pf, pe))
            pc.append([pf.pack(), pe.pack()])
        index = {c.name: i for i, c in enumerate(self.config.cpgs)}
        syn = [syn.ends() for syn in self.config.synapses]
        syn_src = np.array([N_CPG_STATES * index[s] + 2 * ss for (s, ss), _ in syn], dtype=np.int64)
        syn_dst = np.array([2 * index[d] + ds for _, (d, ds) in syn], dtype=np.int64)
        syn_wk = np.array([[s.weight, s.slope_k] for s in self.config.synapses]).reshape(-1, 2)
        load_row = np.array([-1 if not c.load.foot else O_GRF + _GRF_FY[c.load.foot] for c in self.config.cpgs],
                            dtype=np.int64)  # fmt: skip
        load_w = np.array([[c.load.mn_f, c.load.mn_e, c.load.rg_f, c.load.rg_e] for c in self.config.cpgs])
        self.network = Network(np.ascontiguousarray(np.array(pc).reshape(-1)), np.array([N_PARAMS], dtype=np.int64),
                               jdof, wmap, syn_src, syn_dst, np.ascontiguousarray(syn_wk), load_row, load_w,
                               np.array([1.0 / self.body.params.body_weight]),
                               np.array([self._load_delay_substeps(load_row)]))  # fmt: skip
        self.flexor_muscles = tuple(int(i) for i in np.flatnonzero(wmap[:, 0].sum(0)))
        self.extensor_muscles = tuple(int(i) for i in np.flatnonzero(wmap[:, 1].sum(0)))
        self.neutral = np.array([neutral_command(pf) for pf, _ in self.side_params])
        self._fresh: LoopState | None = None  # the initial state of one loop, computed on first reset
        self._run, self._run1 = loop_kernels(type(self.body.handle))  # (bit-identical; run1: scalar code for one)
        self.kernels = (self._run, self._run1)  # (batched, one env): the compiled loops advance() calls
        self._run_rows = kernel_for(K.loop_run_rows, type(self.body.handle))  # (a row range, without the GIL)
        self.threads = available_cores()
        self._pool: ThreadPoolExecutor | None = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_pool"] = None  # (threads are not pickled; a copy starts its own on first use)
        return state

    # ------------------------------------------------------------------------------------------------------------
    def with_body_params(self, params: Gait2deParams) -> ClosedLoop:
        """The same loop with other body parameters."""
        return ClosedLoop(self.config, params, aid=self.body.aid)

    def initial_state(self, n: int = 1) -> LoopState:
        """``n`` loops at rest: legs hanging at the configured angles, muscles isometric, CPGs at their initial
        values (the start pulse at ``kick_onset`` desynchronises them)."""
        q = np.zeros(layout.NDOF)
        q[layout.TRUNK_Q] = _STANDING_TRUNK if self.config.initial_trunk is None else self.config.initial_trunk
        q[layout.TRUNK_Q.stop :] = self.config.initial_joint_angles
        qd = None if self.config.initial_speeds is None else np.array(self.config.initial_speeds)
        x0 = self.body.initial_state(q, qd)  # (a held trunk's coordinates are replaced by fixed_trunk)
        load0 = self._loads(x0)
        y0 = np.concatenate([x0] + [p.y0 for p, _ in self.side_params])
        nu = layout.NMUS
        return LoopState(
            y=np.tile(y0, (n, 1)),
            t=np.zeros(n),
            hist=np.tile(x0[self.network.jdof][None, :, None], (n, 1, HIST_LEN)),
            hpos=np.zeros(n, dtype=np.int64),
            u=np.zeros((n, nu)),
            layers=np.zeros((n, self.n_cpg, NLAY)),
            forces=np.zeros((n, nu)),
            status=np.zeros(n, dtype=np.int64),
            load=np.tile(load0, (n, 1)),
            lhist=np.tile(load0[None, :, None], (n, 1, HIST_LEN)),
        )

    def _load_delay_substeps(self, load_row: np.ndarray) -> float:
        if not np.any(load_row >= 0):
            return 0.0
        return max(self.config.load_delay / self.h, 1.0)  # (range checked by LoopConfig)

    def _loads(self, x: np.ndarray) -> np.ndarray:
        """Each CPG's load-sensor input (body weights) at body states ``x`` (..., 50): (..., n_cpg), 0 without a
        sensor (the ground reaction does not depend on the excitations: evaluated with none)."""
        rows = self.network.load_row
        if not np.any(rows >= 0):
            return np.zeros((*x.shape[:-1], self.n_cpg))
        grf = self.body.dynamics(x, np.zeros((*x.shape[:-1], layout.NMUS))).grf
        return np.where(rows >= 0, grf[..., np.maximum(rows - O_GRF, 0)] * self.network.load_scale[0], 0.0)

    def reset_rows(self, state: LoopState, mask: np.ndarray) -> None:
        """Reset the selected rows of ``state`` to the initial state."""
        if self._fresh is None:
            self._fresh = self.initial_state(1)
        for arr, fresh in zip(state, self._fresh, strict=True):
            arr[mask] = fresh[0]

    def settle_rows(self, state: LoopState, rows: np.ndarray) -> None:
        """Put the muscles of ``rows`` in isometric equilibrium (dLce/dt = 0) at their current posture and activation,
        and fill their sensory delay lines with their current joint angles (after a reset perturbed the posture)."""
        y = state.y
        y[rows, layout.LCE] = self.body.equilibrium_lce(y[rows, layout.Q], y[rows, layout.ACT])
        state.hist[rows] = y[rows][:, self.network.jdof][:, :, None]
        if np.any(self.network.load_row >= 0):
            load = self._loads(y[rows, : layout.NSTATES])
            state.load[rows] = load
            state.lhist[rows] = load[..., None]

    def refresh_outputs(self, state: LoopState, rows: np.ndarray, packed_commands: np.ndarray,
                        mods: LoopModifiers) -> None:  # fmt: skip
        """Recompute excitations, layer outputs and forces of ``rows`` at their current state (no time advance)."""
        sub = LoopState(*(arr[rows] for arr in state))
        self.advance(sub, np.ascontiguousarray(packed_commands[rows]), mods.rows(rows), 0)
        for name in ("u", "layers", "forces", "status"):
            getattr(state, name)[rows] = getattr(sub, name)

    def command_buffer(self, n: int) -> np.ndarray:
        """A packed-command array (n, n_cpg, C_HEADER) of constant commands: each CPG's neutral command; overwrite
        entries with :meth:`write_commands`."""
        buf = np.zeros((n, self.n_cpg, C_HEADER))
        for c, (pf, _) in enumerate(self.side_params):
            buf[:, c] = MLRCommand.for_params(pf).pack()
        return buf

    @staticmethod
    def write_commands(buf: np.ndarray, command: np.ndarray) -> None:
        """Write constant physical commands (n, n_cpg, N_COMMAND) (:mod:`nms_gym.neural.command` order) into a
        packed buffer.

        Raises:
            ValueError: ``command`` is not of shape (n, n_cpg, N_COMMAND) for the buffer's n and n_cpg (no
                broadcasting).
        """
        if command.shape != (*buf.shape[:2], N_COMMAND):
            raise ValueError(f"command: expected shape {(*buf.shape[:2], N_COMMAND)}, got {command.shape}")
        write_packed(buf, command)

    def advance(self, state: LoopState, packed_commands: np.ndarray, mods: LoopModifiers, nsub: int) -> None:
        """Advance every loop by ``nsub`` substeps (in place). Failed rows get ``state.status > 0``.

        Raises:
            ValueError: a sensory delay outside [0, HIST_LEN) substeps (the delay line would wrap around).
        """
        n = state.y.shape[0]
        cmd = np.ascontiguousarray(packed_commands)
        if n >= PARALLEL_MIN_ROWS and self.threads > 1:
            bad = self._advance_threads(state, cmd, mods, nsub)
        else:
            args = (self.body.handle, state, cmd, self.network, mods, self.h, nsub)
            bad = self._run1(*args) if n == 1 else self._run_rows(*args, 0, n)  # (loop_run's call, one kernel less)
        if bad >= 0:
            raise ValueError(
                f"sensor_delay: expected 0..{HIST_LEN - 1} substeps ({(HIST_LEN - 1) * self.h:g} s), "
                f"got {mods.sensor_delay[bad]} (env {bad}); nothing was advanced"
            )

    def thread_pool(self, k: int) -> ThreadPoolExecutor:
        """The loop's pool of at least ``k`` worker threads (made on first use; tasks run their row ranges on it)."""
        if self._pool is None or self._pool._max_workers < k:
            self._pool = ThreadPoolExecutor(max_workers=k, thread_name_prefix="nms_gym-loop")
        return self._pool

    def _advance_threads(self, state: LoopState, cmd: np.ndarray, mods: LoopModifiers, nsub: int) -> int:
        """:meth:`advance` of a batch split into :attr:`threads` contiguous row ranges (whole blocks of LANES rows),
        one thread each; bit-identical to one call over all rows."""
        n = state.y.shape[0]
        blocks = -(-n // K.LANES)
        k = min(self.threads, blocks)
        edges = [min(n, K.LANES * (blocks * j // k)) for j in range(k + 1)]
        pool = self.thread_pool(k)
        args = (self.body.handle, state, cmd, self.network, mods, self.h, nsub)
        futures = [pool.submit(self._run_rows, *args, edges[j], edges[j + 1]) for j in range(k)]
        results = [f.result() for f in futures]  # (the delay check is the same in each: all pass or all fail)
        return max(results)

    # ------------------------------------------------------------------------------------------------------------
    def simulate(
        self,
        t_end: float,
        commands: MLRCommand | tuple[MLRCommand, ...] | None = None,
        sample_dt: float = 0.01,
        progress: Callable[[float], None] | None = None,
    ) -> LoopTrace:
        """Run one loop for ``t_end`` s under (time-varying) MLR commands; record every ``sample_dt``.

        Raises:
            LoopDiverged: if the state becomes non-finite (the message gives the time).
        """
        if commands is None:
            commands = tuple(MLRCommand.for_params(p) for p, _ in self.side_params)
        elif isinstance(commands, MLRCommand):
            commands = (commands,) * self.n_cpg
        if len(commands) != self.n_cpg:
            raise ValueError(f"commands: expected {self.n_cpg} MLRCommand(s), got {len(commands)}")
        packs = [c.pack() for c in commands]
        length = max(len(p) for p in packs)
        cmd = np.zeros((1, self.n_cpg, length))
        for i, p in enumerate(packs):
            cmd[0, i, : len(p)] = p
        for name, val in (("t_end", t_end), ("sample_dt", sample_dt)):
            if isinstance(val, bool) or not (isinstance(val, int | float) and np.isfinite(val) and val > 0):
                raise ValueError(f"{name}: expected a positive finite number of seconds, got {val!r}")
        nsamp = round(t_end / sample_dt)
        nsub = round(sample_dt / self.h)
        if nsamp < 1 or abs(nsamp * sample_dt - t_end) > 1e-9 * max(1.0, t_end):
            raise ValueError(f"t_end: must be a positive multiple of sample_dt={sample_dt}, got {t_end}")
        if nsub < 1 or abs(nsub * self.h - sample_dt) > 1e-12:
            raise ValueError(f"sample_dt: must be a multiple of the substep {self.h} s, got {sample_dt}")
        check_recording("ClosedLoop.simulate", f"t_end = {t_end:g} s at sample_dt = {sample_dt:g} s", nsamp + 1,
                        8 * (self.ny + 2 * layout.NMUS + self.n_cpg * NLAY + 1), "shorten t_end or raise sample_dt")
        mods = LoopModifiers.neutral(1)
        st = self.initial_state(1)
        self.advance(st, cmd, mods, 0)  # outputs at t = 0
        rec = _Recorder(nsamp + 1, self.ny, self.n_cpg)
        rec.store(0, st)
        for k in range(1, nsamp + 1):
            self.advance(st, cmd, mods, nsub)
            if st.status[0]:
                t_fail = float(st.t[0])
                raise LoopDiverged(f"closed loop: state became non-finite at t = {t_fail:.4f} s", t_fail, 0)
            rec.store(k, st)
            if progress is not None:
                progress(k * sample_dt)
        return rec.trace(np.arange(nsamp + 1) * sample_dt, self)


class _Recorder:
    def __init__(self, n: int, ny: int, ncpg: int):
        self.y = np.empty((n, ny))
        self.u = np.empty((n, layout.NMUS))
        self.layers = np.empty((n, ncpg, NLAY))
        self.forces = np.empty((n, layout.NMUS))

    def store(self, k: int, st: LoopState) -> None:
        self.y[k] = st.y[0]
        self.u[k] = st.u[0]
        self.layers[k] = st.layers[0]
        self.forces[k] = st.forces[0]

    def trace(self, t: np.ndarray, loop: ClosedLoop) -> LoopTrace:
        return LoopTrace(t=t, y=self.y, u=self.u, layers=self.layers, forces=self.forces, n_cpg=loop.n_cpg)


@dataclass(frozen=True)
class LoopTrace:
    """A recorded closed-loop run. Arrays share the time axis ``t`` (s)."""

    t: np.ndarray
    y: np.ndarray  # (K, ny) combined state
    u: np.ndarray  # (K, 16) excitations
    layers: np.ndarray  # (K, n_cpg, 6) PF_F, PF_E, MN_F, MN_E, SN_F, SN_E
    forces: np.ndarray  # (K, 16) N
    n_cpg: int

    @property
    def x(self) -> np.ndarray:
        """Body states (K, 50)."""
        return self.y[:, : layout.NSTATES]

    def joint(self, name: str) -> np.ndarray:
        """Angle (rad) of a generalised coordinate, e.g. ``"R_hip"``."""
        return self.y[:, layout.dof_index(name)]

    def joint_speed(self, name: str) -> np.ndarray:
        """Angular speed (rad/s) of a generalised coordinate."""
        return self.y[:, layout.QDOT.start + layout.dof_index(name)]

    def rg(self, cpg: int = 0) -> np.ndarray:
        """RG states (K, 4) = V_F, q_F, V_E, q_E of CPG ``cpg``."""
        r0 = layout.NSTATES + N_CPG_STATES * cpg
        return self.y[:, r0 : r0 + N_CPG_STATES]

    def lce(self, muscle: str) -> np.ndarray:
        """Normalised CE length of a muscle."""
        return self.y[:, layout.LCE.start + layout.muscle_index(muscle)]
