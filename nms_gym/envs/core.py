"""The batched engine behind both the single and the vector hip-swing env.

Every environment quantity has a leading axis of ``n`` environments; a single env is ``n = 1``. The engine wires
the closed loop (:mod:`nms_gym.loop`), the task (:mod:`nms_gym.tasks`), the impairments
(:mod:`nms_gym.impairments`) and the specs (:mod:`nms_gym.envs.spec`) together; it holds no model equations.
Randomness: one ``numpy.random.Generator`` per environment row, used only when that row is reset, so a batch of
``n`` rows seeded ``s, s+1, …`` is bit-for-bit the same as ``n`` single envs with those seeds.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numba as nb
import numpy as np

from ..body import layout
from ..impairments import ImpairmentTarget, build_impairments
from ..loop import ClosedLoop, LoopConfig, LoopModifiers
from ..loop._kernels import write_commands
from ..loop.closed_loop import COMMAND_COLUMNS
from ..metrics import clinical_metrics
from ..tasks import REWARD_TERMS, SwingTrackingTask, TaskParams, task_step
from . import spec

NEUTRAL_COMMAND = np.array([0.0, 10.0, 1.0, 0.0])  # i_inj, sigma_s, alpha_MLR, theta_MLR: the paper's constant command
# rad, peak-to-peak hip swing counted as full activity (tremor gate = 1 - activity): a 1 rad swing halves a resting
# tremor [design]
ACTIVITY_REF_RAD = 2.0
HISTORY_S = 2.5  # s, longest window of the amplitude estimate (a period beyond it is cut to it)
METRICS_WARMUP_S = 3.0  # s, start of the episode excluded from the clinical metrics (the rhythm's start-up transient)
TRACE_CAPACITY = 20_000  # control steps of hip angle kept per episode for the clinical metrics


@nb.njit(cache=True)
def _commands_in(action, clipped, agent_command, command, packed, cols, pack):
    """The step's inputs in one compiled call: ``clipped`` and ``agent_command`` from the (n, 4) ``action``
    (:func:`spec.clip_and_map`), ``command[:, c] = agent_command`` for every CPG, and, if ``pack``, those commands
    written into the packed commands (:func:`nms_gym.loop._kernels.write_commands`). Returns -1, or the first row
    holding a non-finite action (then nothing is written)."""
    bad = spec.clip_and_map(action, clipped, agent_command)
    if bad >= 0:
        return bad
    for e in range(command.shape[0]):
        for c in range(command.shape[1]):
            for k in range(command.shape[2]):
                command[e, c, k] = agent_command[e, k]
    if pack:
        write_commands(packed, command, cols)
    return -1


@nb.njit(cache=True)
def _after_loop(status, failed, y, hip_col, t, U, driven, action, prev_action, terms, steps, trace, task_state):
    """Everything after the closed loop in one compiled call: ``failed`` = status > 0, the task's estimates and
    reward terms (:func:`nms_gym.tasks.task_step` with the task's ``kernel_state``), ``prev_action = action``, and
    ``steps += 1`` with ``trace[i, min(steps, capacity)]`` = the hip angle ``y[i, hip_col]``."""
    n = y.shape[0]
    hip = np.empty(n)
    for i in range(n):
        failed[i] = status[i] > 0
        hip[i] = y[i, hip_col]
    dt, alpha, hist, pos, filled, mean, prev, last_cross, period_est, amp_est, target, target_next, change_time, w = (
        task_state
    )
    task_step(t, hip, U, driven, action, prev_action, terms, dt, alpha, hist, pos, filled, mean, prev, last_cross,
              period_est, amp_est, target, target_next, change_time, w)  # fmt: skip
    cap = trace.shape[1] - 1
    for i in range(n):
        for k in range(action.shape[1]):
            prev_action[i, k] = action[i, k]
        steps[i] += 1
        trace[i, min(steps[i], cap)] = hip[i]


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool) and math.isfinite(v)


@dataclasses.dataclass(frozen=True)
class EngineConfig:
    """Resolved construction arguments (all JSON-friendly)."""

    control_dt: float
    substep: float | None
    impairments: Any
    task: dict | None
    initial_noise: float
    max_episode_steps: int | None


class HipSwingEngine:
    """``n`` hip-swing environments advanced together."""

    def __init__(self, n: int, cfg: EngineConfig):
        if not isinstance(n, int) or n < 1:
            raise ValueError(f"num_envs: expected a positive integer, got {n!r}")
        if not (_is_number(cfg.control_dt) and cfg.control_dt > 0):
            raise ValueError(f"control_dt: expected a positive number of seconds, got {cfg.control_dt!r}")
        if not (_is_number(cfg.initial_noise) and cfg.initial_noise >= 0):
            raise ValueError(f"initial_noise: expected a non-negative angle in rad, got {cfg.initial_noise!r}")
        if cfg.substep is not None and not (_is_number(cfg.substep) and cfg.substep > 0):
            raise ValueError(f"substep: expected a positive number of seconds or None, got {cfg.substep!r}")
        self.n = n
        self.cfg = cfg
        loop_cfg = LoopConfig.hip_swing()
        if cfg.substep is not None:
            loop_cfg = dataclasses.replace(loop_cfg, substep=float(cfg.substep))
        nsub = cfg.control_dt / loop_cfg.substep
        if abs(nsub - round(nsub)) > 1e-9 or round(nsub) < 1:
            raise ValueError(
                f"control_dt: must be a positive multiple of the integrator substep {loop_cfg.substep} s, "
                f"got {cfg.control_dt}"
            )
        self.nsub = round(nsub)
        base = ClosedLoop(loop_cfg)
        self.target = ImpairmentTarget(
            flexors=base.flexor_muscles, extensors=base.extensor_muscles, n_cpg=base.n_cpg,
            substep_dt=loop_cfg.substep, control_dt=cfg.control_dt,
        )  # fmt: skip
        self.impairments = build_impairments(cfg.impairments, self.target)
        params = base.body.params
        for imp in self.impairments:
            params = imp.body_params(params)
        self.loop = base if params == base.body.params else base.with_body_params(params)
        tp = TaskParams.default() if not cfg.task else TaskParams.default().updated(dict(cfg.task))
        history = math.ceil(HISTORY_S / cfg.control_dt) + 2
        self.task = SwingTrackingTask(tp, n, cfg.control_dt, history)

        leg = self.loop.config.cpgs[0].joint[0]  # "R" or "L"
        self.joints = [layout.dof_index(f"{leg}_{j}") for j in ("hip", "knee", "ankle")]
        self.flexor = self.loop.flexor_muscles[0]
        self.extensor = self.loop.extensor_muscles[0]
        self.fmax = np.array([self.loop.body.params.muscles[i].fmax for i in (self.flexor, self.extensor)])

        self.state = self.loop.initial_state(n)
        self.cmd = self.loop.command_buffer(n)
        self.mods = LoopModifiers(n)
        self.command = np.tile(NEUTRAL_COMMAND, (n, self.loop.n_cpg, 1))  # effective physical command
        self.agent_command = np.tile(NEUTRAL_COMMAND, (n, 1))
        self.prev_action = np.tile(spec.to_normalised(NEUTRAL_COMMAND), (n, 1))
        self.steps = np.zeros(n, dtype=np.int64)
        self.trace = np.zeros((n, TRACE_CAPACITY + 1))
        self.failed = np.zeros(n, dtype=bool)
        # per-step buffers and index maps of the compiled observation / reward helpers
        self._action = np.zeros((n, len(spec.ACTIONS)))
        self._terms = np.zeros((n, len(REWARD_TERMS) + 1))  # the terms, then their sum (the reward)
        self._term_views = {k: self._terms[:, j] for j, k in enumerate(REWARD_TERMS)}
        self._driven = np.array([self.flexor, self.extensor], dtype=np.int64)
        j = self.joints
        self._obs_yidx = np.array(
            [*j, 9 + j[0], 9 + j[1], 9 + j[2], 50, 51, 52, 53,
             34 + self.flexor, 34 + self.extensor, 18 + self.flexor, 18 + self.extensor],
            dtype=np.int64,
        )  # fmt: skip
        for imp in self.impairments:  # allocate their per-env state; every row is re-drawn at its reset
            imp.reset(np.random.default_rng(0), n)

    # ------------------------------------------------------------------------------------------------------------
    def reset_rows(self, rows: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Start new episodes in ``rows``, drawing all their randomness from ``rngs`` (one per row)."""
        rows = np.asarray(rows, dtype=np.int64)
        mask = np.zeros(self.n, dtype=bool)
        mask[rows] = True
        self.loop.reset_rows(self.state, mask)
        q = np.zeros((len(rows), layout.NDOF))
        q[:, :3] = self.loop.config.fixed_trunk
        q[:, 3:] = self.loop.config.initial_joint_angles
        for k, rng in enumerate(rngs):
            q[k, self.joints[:2]] += rng.uniform(-self.cfg.initial_noise, self.cfg.initial_noise, 2)  # hip, knee
        x = np.zeros((len(rows), layout.NSTATES))
        x[:, layout.Q] = q
        x[:, layout.LCE] = self.loop.body.equilibrium_lce(q)  # muscles isometric at rest (a = 0)
        self.state.y[rows, : layout.NSTATES] = x
        self.state.hist[rows] = self.state.y[rows][:, self.loop.jdof][:, :, None]
        self.agent_command[rows] = NEUTRAL_COMMAND
        self.command[rows] = NEUTRAL_COMMAND
        self.prev_action[rows] = spec.to_normalised(NEUTRAL_COMMAND)
        self.steps[rows] = 0
        self.failed[rows] = False
        hip = self.state.y[:, self.joints[0]]
        self.task.reset_rows(rows, rngs, hip)
        for imp in self.impairments:
            for i, rng in zip(rows, rngs, strict=True):
                imp.reset(rng, self.n, mask=np.eye(1, self.n, i, dtype=bool)[0])
        self.trace[rows, 0] = hip[rows]
        # outputs (excitations, layers, forces) of the reset rows at their initial state, before any impairment acts
        self.mods.reset(mask)
        self.loop.write_commands(self.cmd, self.command)
        self.loop.refresh_outputs(self.state, rows, self.cmd, self.mods)

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance all rows one control step. Returns (reward terms dict, total reward, terminated, info arrays),
        all fresh arrays."""
        terms, reward, terminated = self.advance(action)
        return {k: v.copy() for k, v in terms.items()}, reward.copy(), terminated, self.info(terms)

    def advance(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """:meth:`step` without building the info arrays: (reward terms, total reward, terminated). The arrays
        are the engine's buffers, overwritten by the next step (copy what you keep)."""
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (self.n, len(spec.ACTIONS)):
            raise ValueError(f"action: expected shape {(self.n, len(spec.ACTIONS))}, got {action.shape}")
        impaired = bool(self.impairments)
        if _commands_in(action, self._action, self.agent_command, self.command, self.cmd, COMMAND_COLUMNS,
                        not impaired) >= 0:  # fmt: skip
            bad = np.argwhere(~np.isfinite(action))
            raise ValueError(f"action: non-finite values at {bad.tolist()} (expected finite numbers in [-1, 1])")
        st = self.state
        if impaired:
            self.mods.reset()
            activity = np.clip(self.task.amp_est / ACTIVITY_REF_RAD, 0.0, 1.0)
            for imp in self.impairments:  # shapes fixed at construction, every row reset: the checks hold
                imp.apply_checked_by_caller(st.t, self.command, self.mods, activity)
            self.loop.write_commands(self.cmd, self.command)
        self.loop.advance(st, self.cmd, self.mods, self.nsub)
        _after_loop(st.status, self.failed, st.y, self.joints[0], st.t, st.u, self._driven, self._action,
                    self.prev_action, self._terms, self.steps, self.trace, self.task.kernel_state)  # fmt: skip
        return self._term_views, self._terms[:, len(REWARD_TERMS)], self.failed.copy()

    # ------------------------------------------------------------------------------------------------------------
    def observation(self) -> np.ndarray:
        """(n, n_obs) float32 observations."""
        obs = np.empty((self.n, len(spec.OBSERVATIONS)), dtype=np.float32)
        t = self.task
        spec.gather_observation(
            self.state.y, self._obs_yidx, self.state.layers, self.state.forces, self._driven, self.fmax, t.target,
            t.period_est, t.amp_est, self.prev_action, obs,
        )  # fmt: skip
        return obs

    def info(self, terms: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """Per-row info arrays (physical units)."""
        y = self.state.y
        info = {
            "time": self.state.t.copy(),
            "hip_angle": y[:, self.joints[0]].copy(),
            "knee_angle": y[:, self.joints[1]].copy(),
            "ankle_angle": y[:, self.joints[2]].copy(),
            "command": self.agent_command.copy(),
            "effective_command": self.command[:, 0, :].copy(),
            "excitation_flexor": self.state.u[:, self.flexor].copy(),
            "excitation_extensor": self.state.u[:, self.extensor].copy(),
            "target_period_s": self.task.target[:, 0].copy(),
            "target_amplitude_rad": self.task.target[:, 1].copy(),
            "period_estimate_s": np.where(np.isfinite(self.task.period_est), self.task.period_est, 0.0),  # 0 = unknown
            "amplitude_estimate_rad": self.task.amp_est.copy(),
        }
        if terms is not None:
            for k in REWARD_TERMS:
                info[k] = terms[k].copy()
        for imp in self.impairments:
            for k, v in imp.state_info().items():
                info[k] = np.asarray(v).copy()
        return info

    def info_row(self, row: int, terms: dict[str, np.ndarray] | None = None) -> dict[str, Any]:
        """:meth:`info` of one row (same keys, same order), as Python floats and (4,) command arrays: the single
        env's info, built without the per-row arrays."""
        st, task = self.state, self.task
        y, u, j = st.y, st.u, self.joints  # (ndarray.item: the cheapest scalar read; this runs every single-env step)
        pe = task.period_est.item(row)
        info: dict[str, Any] = {
            "time": st.t.item(row),
            "hip_angle": y.item(row, j[0]),
            "knee_angle": y.item(row, j[1]),
            "ankle_angle": y.item(row, j[2]),
            "command": self.agent_command[row].copy(),
            "effective_command": self.command[row, 0, :].copy(),
            "excitation_flexor": u.item(row, self.flexor),
            "excitation_extensor": u.item(row, self.extensor),
            "target_period_s": task.target.item(row, 0),
            "target_amplitude_rad": task.target.item(row, 1),
            "period_estimate_s": pe if math.isfinite(pe) else 0.0,
            "amplitude_estimate_rad": task.amp_est.item(row),
        }
        if terms is not None:
            for k in REWARD_TERMS:
                info[k] = terms[k].item(row)
        for imp in self.impairments:
            for k, v in imp.state_info().items():
                val = np.asarray(v)[row]
                info[k] = val.copy() if isinstance(val, np.ndarray) else val.item()
        return info

    def episode_metrics(self, row: int) -> dict[str, float]:
        """Clinical metrics of the current episode of ``row`` (hip angle at the control rate, after the warm-up)."""
        k = int(min(self.steps[row], TRACE_CAPACITY))
        t = np.arange(k + 1) * self.cfg.control_dt
        return clinical_metrics(t, self.trace[row, : k + 1], t_from=min(METRICS_WARMUP_S, 0.5 * t[-1]))

    def body_stick(self, row: int) -> tuple[np.ndarray, np.ndarray]:
        """Stick-figure points (20) and activations (16) of ``row`` for rendering."""
        x = self.state.y[row, : layout.NSTATES]
        return self.loop.body.dynamics(x, np.zeros(layout.NMUS)).stick, x[layout.ACT]
