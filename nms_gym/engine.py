"""The engine: ``n`` environment rows of one task on one closed loop, with impairments, advanced together.

Every environment quantity has a leading axis of ``n`` rows; a single env is ``n = 1``. The engine composes the task
(:mod:`nms_gym.tasks`, which chooses the network it runs on), the closed loop (:mod:`nms_gym.loop`) and the
impairments (:mod:`nms_gym.impairments`); it holds no model equations and no task logic. One control step:

1. the action (n, A) is checked, clipped to [-1, 1] and mapped to every CPG's physical command by the task's
   :class:`~nms_gym.tasks.CommandMap` (one compiled call, which also counts the step) — or, with an upper controller
   (:mod:`nms_gym.upper`, ``upper_controller="bg"``), mapped to the controller's inputs (cortical drive, or a
   stimulator), whose output becomes the command;
2. the impairments perturb the commands and the loop modifiers (Python, only when there are impairments);
3. the closed loop integrates the control step (compiled; a large batch over the cores in row ranges), split at the
   substeps of any pushes on the trunk (:meth:`Engine.schedule_push`, :class:`RandomPushes`: impulses, a
   perturbation of any free-body task);
4. the task's optional Python hook (:meth:`~nms_gym.tasks.Task.prepare_step`), then one compiled call marks rows
   whose state became non-finite (termination code ``NUMERICAL_FAILURE``), runs the task's step kernel (estimates,
   reward terms, its own termination codes; :func:`nms_gym.tasks.task_step`), sums the reward terms into the reward,
   keeps the action for the next step and writes the observations (:func:`nms_gym.tasks.task_observe`).

A task on a network with an equilibrium aid has a per-row aid level (:meth:`~nms_gym.tasks.Task.aid_levels`), set by
``reset_rows(..., aid=)`` or :meth:`Engine.set_next_aid` and applied as the loop's per-row aid gain.

Randomness: one ``numpy.random.Generator`` per row, used only when that row is reset, so a batch of ``n`` rows
seeded ``s, s+1, …`` is bit for bit the same as ``n`` single envs with those seeds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numba as nb
import numpy as np

from ._compile import announce_compilation
from ._limits import MAX_EPISODE_STEPS
from ._structs import kernel_for
from .body import layout
from .impairments import CALIBRATIONS, ImpairmentTarget, build_impairments
from .loop import ClosedLoop, LoopModifiers
from .neural.command import N_COMMAND, write_packed
from .tasks import (
    NUMERICAL_FAILURE,
    TASKS,
    Task,
    check_tables,
    map_actions,
    observation_bounds,
    task_observe,
    task_step,
)
from .tasks.base import write_observation
from .upper import UPPER_CONTROLLERS, BGController

__all__ = ["MAX_CONTROL_DT", "MAX_SUBSTEPS", "MIN_SUBSTEP", "Engine", "EngineConfig", "RandomPushes"]

MAX_CONTROL_DT = 1.0
"""s, the longest control step: an upper controller acting less often than once a second is not controlling a
rhythm of ~1 s (and the work of one step stays bounded)."""
MIN_SUBSTEP = 1e-5
"""s, the shortest integrator substep: 100 times below the 1 ms default, where ROS2's error is already ~1e-6 rad
(finer steps only cost time)."""
MAX_SUBSTEPS = 10_000
"""substeps per control step at most (about 30 ms of compute per env and step): bounds the work of one ``step``."""


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool) and math.isfinite(v)


@dataclasses.dataclass(frozen=True)
class EngineConfig:
    """Resolved construction arguments (JSON-friendly).

    Attributes:
        task: a registered task name (``nms_gym.tasks.TASKS``).
        control_dt: control period (s), a multiple of the integrator substep.
        substep: integrator substep (s); None = the network file's.
        impairments: anything :func:`nms_gym.impairments.build_impairments` accepts.
        task_params: overrides of the task's parameters (its TOML's keys).
        episode_steps: the episode length the env assumes (sizes the task's episode trace; None = unknown).
        upper_controller: ``"agent"`` (the action is the command) or ``"bg"`` (the basal ganglia in between); None =
            the task's own (``Task.upper_controller``), else ``"agent"``.
        dopamine: the basal ganglia's dopamine level in [0, 1] (``"bg"`` only); None = the task parameters'
            ``dopamine`` if they have one, else 1 (healthy).
        pushes: random trunk pushes (:class:`RandomPushes`) or None.
        pd_calibration: the impairments' magnitude calibration (``nms_gym/impairments/calibrations/<name>.toml``, ""
            = ``magnitudes.toml`` itself); None = the network's (``LoopConfig.pd_calibration``).
    """

    task: str
    control_dt: float
    substep: float | None = None
    impairments: Any = None
    task_params: dict | None = None
    episode_steps: int | None = None
    upper_controller: str | None = None
    dopamine: float | None = None
    pushes: RandomPushes | None = None
    pd_calibration: str | None = None


@dataclasses.dataclass(frozen=True)
class RandomPushes:
    """Random horizontal pushes on the trunk, a perturbation of any task on a free body.

    Each row's pushes come at intervals drawn uniformly from [0.5, 1.5] × ``interval_s`` (the first one interval
    after the reset), forward or backward with equal probability, each an impulse of ``force_n`` × ``duration_s``
    applied at the integrator substep nearest its time (:meth:`nms_gym.body.Gait2de.apply_impulse`). A row's pushes
    are drawn from a generator seeded, at its reset, from the row's own generator.

    Attributes:
        force_n: the push force (N), > 0. interval_s: the mean time between pushes (s), > 0. duration_s: how long
            the force would act (s), > 0 (only the impulse counts).
    """

    force_n: float
    interval_s: float
    duration_s: float = 0.1

    def __post_init__(self) -> None:
        for name, label in (("force_n", "push_force_n"), ("interval_s", "push_interval_s"),
                            ("duration_s", "push_duration_s")):  # fmt: skip
            v = getattr(self, name)
            if not (_is_number(v) and v > 0):
                raise ValueError(f"{label}: expected a positive finite number, got {v!r}")


@nb.njit(cache=True)
def _commands_in(action, clipped, agent_command, command, group_of_cpg, low, half_range, packed, pack, steps):
    """The step's inputs: ``clipped`` = action (n, A) clipped to [-1, 1]; ``agent_command`` (n, A) its physical
    values (:class:`~nms_gym.tasks.CommandMap`); ``command[:, c]`` = the block of CPG c's group; if ``pack``, those
    commands into the packed commands; ``steps += 1``. Returns -1, or the first row holding a non-finite action
    (then nothing is written)."""
    bad = map_actions(action, clipped, low, half_range, agent_command, steps)
    if bad >= 0:
        return bad
    for i in range(action.shape[0]):
        for c in range(command.shape[1]):
            o = N_COMMAND * group_of_cpg[c]
            for k in range(N_COMMAND):
                command[i, c, k] = agent_command[i, o + k]
    if pack:
        write_packed(packed, command)
    return -1


@nb.njit(cache=True)
def _observe_rows(ks, st, prev_action, obs_raw, info_raw, scale, low, high, obs):
    """Every row's observation and info values (the task's observe kernel, row by row) into ``obs_raw`` /
    ``info_raw`` (physical units), and the observations divided by their scales and clipped into ``obs``."""
    for i in range(obs.shape[0]):
        task_observe(ks, st, i, prev_action, obs_raw, info_raw)
        write_observation(obs_raw[i], scale, low, high, obs, i)


@nb.njit(cache=True)
def _after_loop(ks, st, action, prev_action, steps, terms, code, obs_raw, info_raw, scale, low, high, obs):
    """Row by row: the task's step kernel (its reward terms, and its termination code unless the loop failed, which
    is NUMERICAL_FAILURE); the reward, the terms' plain sum in their order, into the last column of ``terms``;
    ``prev_action = action``; then the observations, as :func:`_observe_rows` (its loop, not a call: a cached
    package kernel is never specialised on a user's task type, see :func:`~nms_gym._structs.kernel_for`)."""
    status = st.status
    n = status.shape[0]
    nt = terms.shape[1] - 1
    for i in range(n):
        c = task_step(ks, st, i, action, prev_action, steps, terms)
        code[i] = NUMERICAL_FAILURE if status[i] > 0 else c
        total = terms[i, 0]
        for j in range(1, nt):
            total += terms[i, j]
        terms[i, nt] = total
    for i in range(n):
        for k in range(action.shape[1]):
            prev_action[i, k] = action[i, k]
    for i in range(n):
        task_observe(ks, st, i, prev_action, obs_raw, info_raw)
        write_observation(obs_raw[i], scale, low, high, obs, i)


def _check_config(n: Any, cfg: EngineConfig) -> None:
    """A ValueError naming the field of the first invalid construction argument."""
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"num_envs: expected a positive integer, got {n!r}")
    if cfg.task not in TASKS:
        raise ValueError(f"task: unknown task {cfg.task!r}; valid are {list(TASKS)}")
    if not (_is_number(cfg.control_dt) and 0 < cfg.control_dt <= MAX_CONTROL_DT):
        raise ValueError(f"control_dt: expected a number of seconds in (0, {MAX_CONTROL_DT:g}], got {cfg.control_dt!r}")
    if cfg.substep is not None and not (_is_number(cfg.substep) and cfg.substep >= MIN_SUBSTEP):
        raise ValueError(f"substep: expected None or a number of seconds >= {MIN_SUBSTEP:g}, got {cfg.substep!r}")
    if cfg.task_params is not None and not isinstance(cfg.task_params, Mapping):
        raise ValueError(f"task: expected a mapping of the task's parameters (its TOML's keys) or None, got "
                         f"{cfg.task_params!r}")  # fmt: skip
    cal = cfg.pd_calibration
    if cal is not None and (not isinstance(cal, str) or (cal and cal not in CALIBRATIONS)):
        raise ValueError(f"pd_calibration: expected None (the network's), '' (magnitudes.toml) or one of "
                         f"{list(CALIBRATIONS)}, got {cal!r}")  # fmt: skip
    es = cfg.episode_steps
    if es is not None and (isinstance(es, bool) or not isinstance(es, int | np.integer)
                           or not 1 <= es <= MAX_EPISODE_STEPS):  # fmt: skip
        raise ValueError(f"episode_steps: expected None or an integer in [1, {MAX_EPISODE_STEPS:,}], got {es!r}")


def _raise_non_finite(action: np.ndarray) -> None:
    bad = np.argwhere(~np.isfinite(action))
    raise ValueError(f"action: non-finite values at {bad.tolist()} (expected finite numbers in [-1, 1])")


def _aid_levels(aid: Any, k: int) -> np.ndarray:
    """``aid`` (a number or ``k`` numbers) as ``k`` levels in [0, 1], or a ValueError naming ``aid``."""
    if isinstance(aid, bool) or (isinstance(aid, np.ndarray) and aid.dtype == np.bool_):
        raise ValueError(f"aid: expected a level in [0, 1] (or one per row), got {aid!r}")
    try:
        a = np.asarray(aid, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"aid: expected a level in [0, 1] (or one per row), got {aid!r}") from None
    if a.ndim == 0:
        a = np.full(k, float(a))
    if a.shape != (k,) or not np.all(np.isfinite(a)) or np.any(a < 0.0) or np.any(a > 1.0):
        raise ValueError(f"aid: expected a level in [0, 1] or {k} of them, got {aid!r}")
    return a


class Engine:
    """``n`` environments of one task advanced together.

    Args:
        n: number of rows.
        cfg: the :class:`EngineConfig`.

    Attributes:
        task: the :class:`~nms_gym.tasks.Task`; ``loop``: the :class:`~nms_gym.loop.ClosedLoop`; ``impairments``:
            the bound impairments; ``state``: the loop state; ``steps``: (n,) control steps of the current
            episodes; ``prev_action``: (n, A) the last clipped normalised actions; ``agent_command``: (n, A) their
            physical values; ``command``: (n, n_cpg, N_COMMAND) the effective physical commands (after impairments).
    """

    def __init__(self, n: int, cfg: EngineConfig):
        _check_config(n, cfg)
        self.n = n
        self.cfg = cfg
        task_cls: type[Task] = TASKS[cfg.task]
        params = task_cls.default_params()
        if cfg.task_params:
            params = params.replace(**dict(cfg.task_params))
        self._build_loop(task_cls.loop_config(params))
        self.task: Task = task_cls(params, self.loop, n, cfg.control_dt, cfg.episode_steps)
        self.upper = self._upper_controller(task_cls, params)
        # the basal ganglia's command is the map's neutral one plus the GPi's modulation: on a network whose CPGs have
        # another neutral command (the walker's sigma_s 10.76), the modulation acts about each CPG's own
        self._upper_offset = None
        if self.upper is not None and not self.task.upper_inputs:
            offset = self.loop.neutral - np.asarray(self.upper.mlr_map.neutral)[None, :]
            self._upper_offset = offset if np.any(offset != 0.0) else None
        self._allocate_rows()
        self._prepare_kernels()
        self._prepare_pushes()

    def _build_loop(self, loop_cfg: Any) -> None:
        """The closed loop of the task's network at the configured substep, with the impairments' body parameters;
        the substeps per control step (``nsub``) and the impairments bound to it."""
        cfg = self.cfg
        if cfg.substep is not None:
            loop_cfg = dataclasses.replace(loop_cfg, substep=float(cfg.substep))
        nsub = cfg.control_dt / loop_cfg.substep
        if abs(nsub - round(nsub)) > 1e-9 or round(nsub) < 1:
            raise ValueError(
                f"control_dt: must be a positive multiple of the integrator substep {loop_cfg.substep} s, "
                f"got {cfg.control_dt}"
            )
        self.nsub = round(nsub)
        if self.nsub > MAX_SUBSTEPS:
            raise ValueError(
                f"control_dt: {cfg.control_dt} s is {self.nsub} substeps of {loop_cfg.substep} s, more than the "
                f"{MAX_SUBSTEPS} a control step may take (raise the substep or shorten the control step)"
            )
        base = ClosedLoop(loop_cfg)
        self.target = ImpairmentTarget(
            flexors=base.flexor_muscles, extensors=base.extensor_muscles, n_cpg=base.n_cpg,
            substep_dt=loop_cfg.substep, control_dt=cfg.control_dt,
            calibration=loop_cfg.pd_calibration if cfg.pd_calibration is None else cfg.pd_calibration,
        )  # fmt: skip
        self.impairments = build_impairments(cfg.impairments, self.target)
        body_params = base.body.params
        for imp in self.impairments:
            body_params = imp.body_params(body_params)
        self.loop = base if body_params == base.body.params else base.with_body_params(body_params)
        self._impaired = bool(self.impairments)
        for imp in self.impairments:  # allocate their per-env state; every row is re-drawn at its reset
            imp.reset(np.random.default_rng(0), self.n)

    def _allocate_rows(self) -> None:
        """The rows' state, commands, actions, step counts, termination codes and reward terms, at the neutral
        command."""
        n, up, cmap = self.n, self.upper, self.task.command
        self.state = self.loop.initial_state(n)
        self.cmd = self.loop.command_buffer(n)
        self.mods = LoopModifiers.neutral(n)
        self.command = np.tile(self.loop.neutral, (n, 1, 1))  # effective physical command
        if up is None:
            self._neutral_agent_command = cmap.neutral_command
            self._neutral_prev_action = cmap.neutral_action
        else:
            self._neutral_agent_command = np.array([f.neutral for f in up.action_fields])
            self._neutral_prev_action = up.neutral_action if self.task.upper_inputs else cmap.neutral_action
        self.agent_command = np.tile(self._neutral_agent_command, (n, 1))
        self.prev_action = np.tile(self._neutral_prev_action, (n, 1))
        self.steps = np.zeros(n, dtype=np.int64)
        self.code = np.zeros(n, dtype=np.int64)  # termination codes of the last step
        self.reasons = ("", "numerical_failure", *self.task.terminations)  # code -> info["termination"]
        self._action = np.zeros((n, self.action_dim))
        self._task_action = np.zeros((n, self.prev_action.shape[1]))  # what the task's kernel sees as the action
        self._terms = np.zeros((n, len(self.task.reward_terms) + 1))  # the terms, then their sum (the reward)
        self._term_views = {k: self._terms[:, j] for j, k in enumerate(self.task.reward_terms)}
        self._max_steps = 0  # the largest step count of any row (grows the task's trace in time)
        self._cmap_arrays = (cmap.group_of_cpg, cmap.low, cmap.half_range)

    def _prepare_kernels(self) -> None:
        """The compiled step and observation of the task's kernel state, its tables' buffers (physical values, info
        columns) and the observations (the task's, then the upper controller's where it appends them)."""
        n, task, up = self.n, self.task, self.upper
        check_tables(f"task {self.cfg.task!r}", task.observations, task.infos)
        self._after_loop = kernel_for(_after_loop, type(task.kernel_state))
        self._observe_rows = kernel_for(_observe_rows, type(task.kernel_state))
        announce_compilation(self.loop.kernels[n == 1], self._after_loop, self._observe_rows, _commands_in)
        scale, low, high = observation_bounds(task.observations)
        self._obs_bounds = (scale, low.astype(np.float64), high.astype(np.float64))
        self._obs_raw = np.zeros((n, len(task.observations)))  # physical values (the kernels'), before scaling
        self._info_raw = np.zeros((n, len(task.infos)))
        # the task's info entries: (key, raw array, column), observed ones with an info key first
        self._info_cols = [(o.info, self._obs_raw, k) for k, o in enumerate(task.observations) if o.info] + [
            (e.name, self._info_raw, k) for k, e in enumerate(task.infos)]  # fmt: skip
        self._upper_obs = up is not None and task.upper_inputs is None  # the controller's entries appended
        self.observations = task.observations + (up.observations if self._upper_obs else ())
        self._n_task_obs = len(task.observations)
        self._obs_shape = (n, len(self.observations))
        self.obs = np.zeros(self._obs_shape, dtype=np.float32)  # the observations of the current states

    def _prepare_pushes(self) -> None:
        """The rows' random-push generators and schedules (the configured :class:`RandomPushes`, checked), and the
        aid levels of their next episodes."""
        n, cfg = self.n, self.cfg
        if cfg.pushes is not None and not isinstance(cfg.pushes, RandomPushes):
            raise ValueError(f"pushes: expected RandomPushes or None, got {type(cfg.pushes).__name__}")
        if cfg.pushes is not None and self.loop.body.fixed_trunk is not None:
            raise ValueError(f"push_force_n: task {cfg.task!r} holds the trunk; pushes need a free body")
        self._push_rngs: list[np.random.Generator | None] = [None] * n  # each row's random-push generator
        self._push_next = np.full(n, np.inf)  # each row's next random push (s of its episode)
        self._push_sign = np.zeros(n)  # its direction
        self._scheduled: list[list[tuple[float, float]]] = [[] for _ in range(n)]  # (time s, impulse N s), sorted
        self._any_push = False
        self._aid_next = np.full(n, np.nan)  # aid levels of the rows' next episodes (NaN: as now; set_next_aid)

    def _upper_controller(self, task_cls: type[Task], params: Any) -> BGController | None:
        cfg = self.cfg
        mode = cfg.upper_controller if cfg.upper_controller is not None else (task_cls.upper_controller or "agent")
        if mode not in UPPER_CONTROLLERS:
            raise ValueError(f"upper_controller: expected one of {list(UPPER_CONTROLLERS)} or None, got {mode!r}")
        if task_cls.upper_controller is not None and mode != task_cls.upper_controller:
            need = task_cls.upper_controller
            raise ValueError(f"upper_controller: task {task_cls.name!r} needs {need!r}, got {mode!r}")
        if mode == "agent":
            if cfg.dopamine is not None:
                raise ValueError("dopamine: only with upper_controller='bg' (the agent stands in for the BG)")
            return None
        dopamine = cfg.dopamine if cfg.dopamine is not None else getattr(params, "dopamine", 1.0)
        return BGController(self.n, cfg.control_dt, dopamine, inputs=task_cls.upper_inputs or "cortex")

    @property
    def action_dim(self) -> int:
        """Length of one row's action."""
        return len(self.upper.action_fields) if self.upper is not None else self.task.command.action_dim

    # ------------------------------------------------------------------------------------------------------------
    def reset_rows(self, rows: np.ndarray, rngs: list[np.random.Generator], aid: Any = None) -> None:
        """Start new episodes in ``rows``, drawing all their randomness from ``rngs`` (one per row).

        Args:
            aid: the equilibrium aid's level of the new episodes, in [0, 1]: one number, or one per row; None = the
                rows' levels as they were (at first the task's ``aid``). Only tasks on a network with an aid.
        """
        rows = np.asarray(rows, dtype=np.int64)
        mask = np.zeros(self.n, dtype=bool)
        mask[rows] = True
        levels = self.task.aid_levels()
        if aid is not None:
            if levels is None:
                raise ValueError(f"aid: task {self.cfg.task!r} runs on a network without an equilibrium aid")
            levels[rows] = _aid_levels(aid, len(rows))
            self._aid_next[rows] = np.nan
        elif levels is not None:  # a level set for the next episodes (set_next_aid)
            nxt = self._aid_next[rows]
            levels[rows] = np.where(np.isnan(nxt), levels[rows], nxt)
            self._aid_next[rows] = np.nan
        if levels is not None:
            self.mods.aid_gain[rows] = levels[rows]
        st = self.state
        self.loop.reset_rows(st, mask)
        self.task.reset_rows(rows, rngs, st)
        self._reset_pushes(rows, rngs)
        self.loop.settle_rows(st, rows)  # muscles isometric at the (perturbed) initial posture, delay line filled
        self.agent_command[rows] = self._neutral_agent_command
        self.command[rows] = self.loop.neutral
        self.prev_action[rows] = self._neutral_prev_action
        if self.upper is not None:  # the rows' circuits at their equilibrium give the first command
            self.command[rows] = self.upper.reset_rows(rows, rngs)[:, None, :]
            if self._upper_offset is not None:
                self.command[rows] += self._upper_offset
            if not self.task.upper_inputs:
                self.prev_action[rows] = self.task.command.to_normalised(self.command[rows, 0, :])
        self.steps[rows] = 0
        self.code[rows] = 0
        self._max_steps = int(self.steps.max())
        for imp in self.impairments:
            for i, rng in zip(rows, rngs, strict=True):
                imp.reset(rng, self.n, mask=np.eye(1, self.n, i, dtype=bool)[0])
        # outputs (excitations, layers, forces) of the reset rows at their initial state, before any impairment acts
        self.mods.reset(mask)
        self.loop.write_commands(self.cmd, self.command)
        self.loop.refresh_outputs(st, rows, self.cmd, self.mods)
        obs = self.obs.copy()  # (a new array: views handed out before the reset keep their values)
        self._observe_rows(self.task.kernel_state, st, self.prev_action, self._obs_raw, self._info_raw,
                           *self._obs_bounds, obs)  # fmt: skip
        if self._upper_obs:
            self.upper.observe(obs[:, self._n_task_obs :])
        self.obs = obs

    def set_next_aid(self, rows: np.ndarray, aid: Any) -> None:
        """The aid's level (in [0, 1], one or one per row) of ``rows``' next episodes, from their next reset on (a
        curriculum's level; episodes in progress keep theirs)."""
        levels = self.task.aid_levels()
        if levels is None:
            raise ValueError(f"aid: task {self.cfg.task!r} runs on a network without an equilibrium aid")
        rows = np.asarray(rows, dtype=np.int64)
        self._aid_next[rows] = _aid_levels(aid, len(rows))

    def advance(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """Advance all rows one control step. Returns (reward terms, reward, termination codes): the engine's
        buffers, overwritten by the next step (copy what you keep). A row has ended when its code is non-zero
        (:attr:`reasons` names it).

        Raises:
            ValueError: ``action`` not of shape (n, action_dim), or non-finite.
        """
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self._action.shape:
            raise ValueError(f"action: expected shape {self._action.shape}, got {action.shape}")
        impaired = self._impaired
        if self.upper is not None:
            task_action = self._through_upper(action)
        elif _commands_in(action, self._action, self.agent_command, self.command, *self._cmap_arrays, self.cmd,
                          not impaired, self.steps) >= 0:  # fmt: skip
            _raise_non_finite(action)
        else:
            task_action = self._action
        return self._advance(task_action)

    def advance_command(self, command: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """:meth:`advance` with every CPG's physical command given directly (n, n_cpg, N_COMMAND), held for the step,
        instead of an action: a study's constant command (e.g. :func:`nms_gym.studies.walking.simulate_walk`), bit for
        bit the command it names. The task sees the neutral action (its smoothness term is then 0); impairments still
        act on the command. Not with an upper controller."""
        if self.upper is not None:
            raise ValueError("command: a physical command bypasses the upper controller; use advance(action)")
        command = np.asarray(command, dtype=np.float64)
        if command.shape != self.command.shape:
            raise ValueError(f"command: expected shape {self.command.shape}, got {command.shape}")
        if not np.all(np.isfinite(command)):
            raise ValueError("command: non-finite values")
        self.command[:] = command
        self.agent_command[:] = command[:, self.task.command.first_cpg, :].reshape(self.n, -1)
        self.steps += 1
        if not self._impaired:
            self.loop.write_commands(self.cmd, self.command)
        self._action[:] = self.prev_action
        return self._advance(self._action)

    def schedule_push(self, row: int, time_s: float, impulse_n_s: float) -> None:
        """A push on ``row``'s trunk at ``time_s`` (s of its current episode): an impulse of ``impulse_n_s`` (N s, +
        forward) at the substep nearest that time (:meth:`nms_gym.body.Gait2de.apply_impulse`); cleared at the row's
        reset."""
        if self.loop.body.fixed_trunk is not None:
            raise ValueError(f"push: task {self.cfg.task!r} holds the trunk; pushes need a free body")
        if not (_is_number(time_s) and _is_number(impulse_n_s)):
            raise ValueError(f"push: expected a finite time (s) and impulse (N s), got {time_s!r}, {impulse_n_s!r}")
        self._scheduled[row].append((float(time_s), float(impulse_n_s)))
        self._scheduled[row].sort()
        self._any_push = True

    def _reset_pushes(self, rows: np.ndarray, rngs: list[np.random.Generator]) -> None:
        for i, rng in zip(rows, rngs, strict=True):
            self._scheduled[i] = []
            if self.cfg.pushes is not None:  # (drawn after the task's draws: without pushes no draw is added)
                self._push_rngs[i] = np.random.default_rng(int(rng.integers(2**63)))
                self._draw_push(i, 0.0)
        self._any_push = self.cfg.pushes is not None or any(self._scheduled)

    def _draw_push(self, i: int, after: float) -> None:
        g = self._push_rngs[i]
        self._push_next[i] = after + self.cfg.pushes.interval_s * g.uniform(0.5, 1.5)
        self._push_sign[i] = 1.0 if g.uniform() < 0.5 else -1.0

    def _push_events(self) -> list[tuple[int, int, float]]:
        """The pushes within the coming control step: (substep, row, impulse), in order."""
        h = self.loop.h
        dt = self.cfg.control_dt
        t = self.state.t
        events = []
        rand = self.cfg.pushes
        due = set(np.flatnonzero(self._push_next < t + dt - 1e-12).tolist())  # (inf without random pushes)
        due.update(i for i, sched in enumerate(self._scheduled) if sched)
        for i in sorted(due):
            end = t[i] + dt - 1e-12
            sched = self._scheduled[i]
            while sched and sched[0][0] < end:
                tp, imp = sched.pop(0)
                events.append((min(self.nsub, max(0, round((tp - t[i]) / h))), i, imp))
            while rand is not None and self._push_next[i] < end:
                tp = self._push_next[i]
                events.append((min(self.nsub, max(0, round((tp - t[i]) / h))), i,
                               self._push_sign[i] * rand.force_n * rand.duration_s))  # fmt: skip
                self._draw_push(i, tp)
        events.sort()
        return events

    def _advance(self, task_action: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """The loop's control step (split at the substeps of pushes), then the task's kernels."""
        self._max_steps += 1
        if self._max_steps > self.task.step_capacity:
            self.task.before_step(self._max_steps)
        st = self.state
        if self._impaired:
            self.mods.reset()
            activity = self.task.activity()
            for imp in self.impairments:  # shapes fixed at construction, every row reset: the checks hold
                imp.apply_unchecked(st.t, self.command, self.mods, activity)
            self.loop.write_commands(self.cmd, self.command)
        events = self._push_events() if self._any_push else ()
        if not events:
            self.loop.advance(st, self.cmd, self.mods, self.nsub)
        else:  # advance to each push's substep, push, go on (a split advance is bit for bit the whole one)
            done = 0
            failed = np.zeros(self.n, dtype=np.int64)
            for k, row, impulse in events:
                if k > done:
                    self.loop.advance(st, self.cmd, self.mods, k - done)
                    failed = np.maximum(failed, np.where(st.status > 0, st.status + done, 0))
                    done = k
                self.loop.body.apply_impulse(st.y[row, : layout.NSTATES], impulse)
            self.loop.advance(st, self.cmd, self.mods, self.nsub - done)
            st.status[:] = np.where(failed > 0, failed, np.where(st.status > 0, st.status + done, 0))
        last_obs = self.obs
        self.obs = np.empty(self._obs_shape, dtype=np.float32)  # a fresh array per step: callers keep views
        if self.task.upper_inputs:
            self.task.take_upper_outputs(self.upper.outputs())
        self.task.prepare_step(st)
        self._after_loop(self.task.kernel_state, st, task_action, self.prev_action, self.steps, self._terms, self.code,
                         self._obs_raw, self._info_raw, *self._obs_bounds, self.obs)  # fmt: skip
        if self._upper_obs:
            self.upper.observe(self.obs[:, self._n_task_obs :])
        failed = self.code == NUMERICAL_FAILURE
        if failed.any():
            self._finite_failed_rows(np.flatnonzero(failed), last_obs)
        return self._term_views, self._terms[:, -1], self.code

    def _finite_failed_rows(self, rows: np.ndarray, last_obs: np.ndarray) -> None:
        """Rows whose state failed end with a finite, in-bounds observation — their last valid one where the new one
        is not finite — and finite reward terms (a non-finite term counts 0)."""
        obs = self.obs[rows]
        bad = ~np.isfinite(obs)
        if bad.any():
            self.obs[rows] = np.where(bad, last_obs[rows], obs)
        terms = self._terms[rows, :-1]
        if not np.all(np.isfinite(terms)):
            terms = np.where(np.isfinite(terms), terms, 0.0)
            self._terms[rows, :-1] = terms
            self._terms[rows, -1] = terms.sum(axis=1)

    def _through_upper(self, action: np.ndarray) -> np.ndarray:
        """The upper controller's step: the clipped action → its inputs → the CPG command of every CPG (written into
        the packed commands unless impairments will rewrite them). Returns what the task's kernel sees as the action:
        the normalised command (tasks scoring the command) or the clipped action (tasks with their own inputs)."""
        own = bool(self.task.upper_inputs)
        cmap = self.task.command
        if self.upper.step(action, self._action, self.agent_command, self.steps, self.command,
                           None if own else self._task_action, cmap.low, cmap.half_range) >= 0:  # fmt: skip
            _raise_non_finite(action)
        if self._upper_offset is not None:
            self.command += self._upper_offset
        if not self._impaired:
            self.loop.write_commands(self.cmd, self.command)
        return self._action if own else self._task_action

    # ------------------------------------------------------------------------------------------------------------
    def observation(self) -> np.ndarray:
        """(n, n_obs) float32 observations of the current states (written by the last step or reset; a new array
        after each of them)."""
        return self.obs

    def info(self, terms: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """Per-row info arrays (physical units): the task's entries (its tables' info keys, as its observe kernel
        wrote them for the current states), time, the commands, the reward terms (if given) and the impairments'
        state."""
        info = {k: raw[:, j].copy() for k, raw, j in self._info_cols}
        info["time"] = self.state.t.copy()
        info["command"] = self.agent_command.copy()
        info["effective_command"] = self.command.reshape(self.n, -1).copy() if self.loop.n_cpg > 1 else \
            self.command[:, 0, :].copy()  # fmt: skip
        if terms is not None:
            for k in self.task.reward_terms:
                info[k] = terms[k].copy()
        for imp in self.impairments:
            for k, v in imp.state_info().items():
                info[k] = np.asarray(v).copy()
        if self.upper is not None:
            info.update(self.upper.info())
        return info

    def info_row(self, row: int, terms: dict[str, np.ndarray] | None = None) -> dict[str, Any]:
        """:meth:`info` of one row (same keys), as Python floats and small arrays: the single env's info, built
        without the per-row arrays (this runs every single-env step)."""
        info = {k: raw.item(row, j) for k, raw, j in self._info_cols}
        info["time"] = self.state.t.item(row)
        info["command"] = self.agent_command[row].copy()
        info["effective_command"] = self.command[row].reshape(-1).copy() if self.loop.n_cpg > 1 else \
            self.command[row, 0, :].copy()  # fmt: skip
        if terms is not None:
            for k in self.task.reward_terms:
                info[k] = terms[k].item(row)
        for imp in self.impairments:
            for k, v in imp.state_info().items():
                val = np.asarray(v)[row]
                info[k] = val.copy() if isinstance(val, np.ndarray) else val.item()
        if self.upper is not None:
            for k, v in self.upper.info().items():
                val = v[row]
                info[k] = val.copy() if isinstance(val, np.ndarray) else val.item()
        return info

    def end_info(self, row: int) -> dict[str, Any]:
        """What the last info of an ending episode adds: ``termination`` (the reason, or ``"time_limit"`` when the
        row has not terminated), ``failure`` (a message, on numerical failure) and the task's episode metrics as
        ``clinical_<name>``."""
        code = int(self.code[row])
        out: dict[str, Any] = {"termination": self.reasons[code] if code else "time_limit"}
        if code == NUMERICAL_FAILURE:
            out["failure"] = f"non-finite state at t = {self.state.t[row]:.4f} s (integrator diverged)"
        elif code and hasattr(self.task, "failure_message") and out["termination"] == "muscle_domain_exit":
            out["failure"] = self.task.failure_message(row, self.state)
        out.update({f"clinical_{k}": v for k, v in self.task.episode_metrics(row, int(self.steps[row])).items()})
        return out

    def body_stick(self, row: int) -> tuple[np.ndarray, np.ndarray]:
        """Stick-figure points (20) and activations (16) of ``row`` for rendering."""
        x = self.state.y[row, : layout.NSTATES]
        return self.loop.body.dynamics(x, np.zeros(layout.NMUS)).stick, x[layout.ACT]
