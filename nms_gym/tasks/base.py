"""The task interface: what a task owns, and the compiled hooks the engine calls every step.

A task says what the upper controller (the agent) observes, how its action becomes the descending commands of the
network's CPGs, what it is rewarded for and when an episode ends. It is one module (``nms_gym/tasks/<name>.py``,
its parameters in ``<name>.toml`` beside it) with:

* a frozen parameter dataclass (``Task.Params``), parsed strictly from the TOML (unknown keys are errors);
* its network (:meth:`Task.loop_config`): the CPG table and body options it runs on;
* its observation table (``Task.observations``, a tuple of :class:`ObsEntry`: physical quantity / scale, clipped to
  finite bounds) and its info table (``Task.infos``, :class:`InfoEntry`: quantities that ``info`` reports but the
  agent does not observe); an observation with an ``info`` key is reported in ``info`` too. The two tables are the
  only description of both: the env docstrings' tables (:func:`markdown_observation_table`), the kernel's column
  names (:func:`field_index`) and the ``info`` keys all come from them;
* its command mode (:class:`CommandMap`: one shared command, one per leg or one per joint);
* its reset draws (:meth:`Task.reset_rows`: initial-state perturbations, targets), from the row's generator only;
* its reward terms (``Task.reward_terms``; the engine sums them, in that order, into the reward) and termination
  reasons (``Task.terminations``);
* its episode metrics (:meth:`Task.episode_metrics`).

**Compiled hooks.** A task keeps its per-row arrays in a :class:`~nms_gym._structs.KernelStruct` (its *kernel state*:
:func:`~nms_gym._structs.struct_class` declares one) and names, in ``Task.kernels``, a :class:`TaskKernels` pair of
compiled functions of **one row**; the engine loops over the rows and calls them (:func:`task_step`,
:func:`task_observe`, resolved to the task's kernels at compile time by ``numba.extending.overload``, so the engine
is never edited for a new task):

* ``step(ks, st, i, action, prev_action, steps, terms) -> code``: row ``i`` after the closed loop advanced one control
  step — ``st`` the :class:`~nms_gym.loop.LoopState` (``st.t[i]`` the time at the end of the step), ``action`` /
  ``prev_action`` (n, A) the clipped normalised actions of this and the previous step, ``steps`` (n,) the step count
  including this step — writes its reward terms into ``terms[i, TERM.<term>]`` (``TERM =
  field_index(reward_terms)``) and returns the task's termination code: 0 none, ``FIRST_TASK_CODE + k`` for
  ``Task.terminations[k]``;
* ``observe(ks, st, i, prev_action, obs, info)``: writes row ``i``'s physical values: ``obs[i, OBS.<name>]`` (``OBS =
  field_index(observations)``) and ``info[i, INFO.<name>]`` (``INFO = field_index(infos)``). The engine divides the
  observations by their scales and clips them (:func:`write_observation`), and reads ``info`` from both arrays.

Termination code 1 (:data:`NUMERICAL_FAILURE`) is the engine's: the state became non-finite.
"""

from __future__ import annotations

import abc
import collections
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

import numba as nb
import numpy as np
from numba.core import types
from numba.extending import overload

from .._structs import KernelStruct
from ..loop import ClosedLoop, LoopConfig, LoopState
from ..neural.command import COMMAND_HIGH, COMMAND_LOW, N_COMMAND

__all__ = [
    "COMMAND_MODES",
    "FIRST_TASK_CODE",
    "NUMERICAL_FAILURE",
    "ActionField",
    "CommandMap",
    "InfoEntry",
    "ObsEntry",
    "Task",
    "TaskKernels",
    "check_tables",
    "field_index",
    "markdown_info_table",
    "markdown_observation_table",
    "observation_bounds",
    "register_task_kernels",
    "task_observe",
    "task_step",
    "write_observation",
]

NUMERICAL_FAILURE = 1
"""Termination code of a row whose state became non-finite (set by the engine)."""
FIRST_TASK_CODE = 2
"""Termination code of a task's first own reason; ``Task.terminations[k]`` is ``FIRST_TASK_CODE + k``."""


# ---- observations ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ObsEntry:
    """One observation: ``observation = physical / scale``, clipped to [low, high].

    Attributes:
        name: identifier.
        unit: unit of the physical quantity.
        scale: divisor (in ``unit``).
        low: lower bound of the observation (normalised).
        high: upper bound (normalised).
        description: what it is (docs).
        info: the ``info`` key under which its physical value (before scaling and clipping) is reported, or None.
    """

    name: str
    unit: str
    scale: float
    low: float
    high: float
    description: str
    info: str | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"ObsEntry {self.name}: scale must be a positive finite number, got {self.scale!r}")
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise ValueError(f"ObsEntry {self.name}: expected finite low < high, got [{self.low}, {self.high}]")


@dataclass(frozen=True)
class InfoEntry:
    """One quantity that ``info`` reports (physical units) and the agent does not observe.

    Attributes:
        name: the ``info`` key.
        unit: its unit.
        description: what it is (docs).
    """

    name: str
    unit: str
    description: str


def field_index(entries: Sequence[ObsEntry | InfoEntry | str]) -> tuple:
    """The column of each entry by name: a namedtuple of ints (``OBS.hip_angle == 0``, …), which compiled kernels read
    as constants (``obs[i, OBS.hip_angle] = …``)."""
    names = [e if isinstance(e, str) else e.name for e in entries]
    return collections.namedtuple("Fields", names)(*range(len(names)))


def check_tables(owner: str, observations: Sequence[ObsEntry], infos: Sequence[InfoEntry]) -> None:
    """Every observation name and info key is unique (a clear error naming the duplicate otherwise)."""
    for what, names in (("observation", [o.name for o in observations]),
                        ("info key", [o.info for o in observations if o.info] + [e.name for e in infos])):  # fmt: skip
        dup = sorted({k for k in names if names.count(k) > 1})
        if dup:
            raise ValueError(f"{owner}: {what}(s) {dup} appear more than once in the tables")


@nb.njit(cache=True)
def map_actions(action, clipped, low, half_range, physical, steps):
    """The agent's normalised actions (n, A) clipped to [-1, 1] into ``clipped`` and mapped affinely to ``physical``
    (``low + (a + 1) · half_range`` per column: a :class:`CommandMap`'s or an upper controller's inputs), each row's
    step counted in ``steps``. Returns -1, or the first row holding a non-finite action (then nothing is written)."""
    n, m = action.shape
    for i in range(n):
        for j in range(m):
            if not np.isfinite(action[i, j]):
                return i
    for i in range(n):
        for j in range(m):
            a = min(max(action[i, j], -1.0), 1.0)
            clipped[i, j] = a
            physical[i, j] = low[j] + (a + 1.0) * half_range[j]
        steps[i] += 1
    return -1


@nb.njit(cache=True, inline="always")
def write_observation(row, scale, low, high, out, i):
    """Row ``i`` of the float32 observations ``out`` = the raw values ``row`` divided by their scale and clipped to
    [low, high]: the normalisation an :class:`ObsEntry` table declares (``scale``, ``low``, ``high`` as float64
    arrays, e.g. from :func:`observation_bounds`)."""
    for k in range(row.shape[0]):
        out[i, k] = np.float32(min(max(row[k] / scale[k], low[k]), high[k]))


def observation_bounds(entries: Sequence[ObsEntry]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(scale float64, low float32, high float32) arrays of an observation table."""
    return (
        np.array([o.scale for o in entries]),
        np.array([o.low for o in entries], dtype=np.float32),
        np.array([o.high for o in entries], dtype=np.float32),
    )


def markdown_observation_table(entries: Sequence[ObsEntry]) -> str:
    """The observation table in Markdown (the env docstrings'), one row per entry."""
    lines = ["| index | observation | physical unit | scale | bounds | info key |", "|---|---|---|---|---|---|"]
    lines += [
        f"| {i} | {o.name} — {o.description} | {o.unit} | {'π' if o.scale == math.pi else f'{o.scale:g}'} | "
        f"[{o.low:g}, {o.high:g}] | "
        f"{'``' + o.info + '``' if o.info else ''} |"
        for i, o in enumerate(entries)
    ]
    return "\n".join(lines)


def markdown_info_table(observations: Sequence[ObsEntry], infos: Sequence[InfoEntry]) -> str:
    """The task's ``info`` entries in Markdown (physical units): the observed ones with an ``info`` key, then the
    info-only ones."""
    lines = ["| key | unit | what |", "|---|---|---|"]
    lines += [f"| ``{o.info}`` | {o.unit} | {o.description.split(' / ')[0]} (observation ``{o.name}``, unscaled) |"
              for o in observations if o.info]  # fmt: skip
    lines += [f"| ``{e.name}`` | {e.unit} | {e.description} |" for e in infos]
    return "\n".join(lines)


# ---- from actions to commands --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ActionField:
    """One entry of an action that is not a CPG command (e.g. a stimulator's setting): ``physical = low + (a + 1) ·
    (high − low) / 2`` for the normalised action ``a`` in [-1, 1].

    Attributes:
        name: identifier (``info["command"]`` order).
        unit: unit of the physical value.
        low, high: physical values at action −1 and +1.
        neutral: the physical value of "no action" (the action held before the first step).
        description: what it is (docs).
    """

    name: str
    unit: str
    low: float
    high: float
    neutral: float
    description: str

    def __post_init__(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise ValueError(f"ActionField {self.name}: expected finite low < high, got [{self.low}, {self.high}]")
        if not self.low <= self.neutral <= self.high:
            raise ValueError(f"ActionField {self.name}: neutral {self.neutral} outside [{self.low}, {self.high}]")


COMMAND_MODES = ("shared", "per_leg", "per_joint")


class CommandMap:
    """How a normalised action in [-1, 1] becomes the physical descending command of every CPG.

    The action is ``n_groups`` blocks of the :data:`~nms_gym.neural.command.COMMAND` fields (i_inj, σs, α_MLR,
    θ_MLR), each mapped affinely from [-1, 1] to the field's [low, high] and given to every CPG of its group:

    * ``"shared"``: one group, every CPG gets the same command;
    * ``"per_leg"``: one group per leg, by the side prefix (``R_``, ``L_``) of the CPG's joint, in order of first
      appearance;
    * ``"per_joint"``: one group per CPG, in table order.

    Attributes:
        mode: the mode.
        groups: the group names.
        group_of_cpg: (n_cpg,) int64 group index of each CPG. first_cpg: (n_groups,) int64 each group's first CPG.
        low, high: (n_groups · N_COMMAND,) physical values at action −1 and +1.
    """

    def __init__(self, mode: str, loop: ClosedLoop):
        if mode not in COMMAND_MODES:
            raise ValueError(f"command_mode: expected one of {list(COMMAND_MODES)}, got {mode!r}")
        cpgs = loop.config.cpgs
        if mode == "shared":
            keys = ["all"] * len(cpgs)
        elif mode == "per_leg":
            keys = [c.joint.split("_", 1)[0] for c in cpgs]
        else:
            keys = [c.name for c in cpgs]
        self.mode = mode
        self.groups = tuple(dict.fromkeys(keys))
        self.group_of_cpg = np.array([self.groups.index(k) for k in keys], dtype=np.int64)
        g = len(self.groups)
        self.low = np.tile(COMMAND_LOW, g)
        self.high = np.tile(COMMAND_HIGH, g)
        self.half_range = 0.5 * (self.high - self.low)
        # the neutral action: each group's first CPG's neutral command
        first = [int(np.flatnonzero(self.group_of_cpg == k)[0]) for k in range(g)]
        self.first_cpg = np.array(first, dtype=np.int64)  # each group's first CPG
        self.neutral_command = np.concatenate([loop.neutral[c] for c in first])
        self.neutral_action = self.to_normalised(self.neutral_command)

    @property
    def n_groups(self) -> int:
        """Number of command groups."""
        return len(self.groups)

    @property
    def action_dim(self) -> int:
        """Length of the action vector: n_groups · N_COMMAND."""
        return self.n_groups * N_COMMAND

    def to_normalised(self, command: np.ndarray) -> np.ndarray:
        """Physical commands (..., action_dim) → normalised actions (no clipping)."""
        return 2.0 * (np.asarray(command) - self.low) / (self.high - self.low) - 1.0

    def to_physical(self, action: np.ndarray) -> np.ndarray:
        """Normalised actions (..., action_dim), clipped to [-1, 1] → physical commands."""
        return self.low + (np.clip(action, -1.0, 1.0) + 1.0) * self.half_range


# ---- compiled hooks ------------------------------------------------------------------------------------------------
class TaskKernels(NamedTuple):
    """A task's compiled step and observation kernels of one row (signatures in the module docstring)."""

    step: Callable[..., Any]
    observe: Callable[..., Any]


_KERNELS: dict[type, TaskKernels] = {}


def register_task_kernels(state_class: type[KernelStruct], kernels: TaskKernels) -> None:
    """Register the kernels called on kernel states of the :class:`~nms_gym._structs.KernelStruct` class
    ``state_class`` (:func:`~nms_gym.tasks.register_task` does it for a task's ``kernel_state_class`` and
    ``kernels``)."""
    if not (isinstance(state_class, type) and issubclass(state_class, KernelStruct)):
        raise TypeError(f"state_class: expected a KernelStruct class, got {state_class!r}")
    if not isinstance(kernels, TaskKernels):
        raise TypeError(f"kernels: expected TaskKernels, got {type(kernels).__name__}")
    _KERNELS[state_class.numba_type_class] = kernels


def _kernels_of(ks: types.Type) -> TaskKernels | None:
    return _KERNELS.get(type(ks)) if isinstance(ks, types.StructRef) else None


def task_step(ks, st, i, action, prev_action, steps, terms):  # pragma: no cover
    """The task's step kernel of row ``i`` (compiled code only; see the module docstring)."""
    raise NotImplementedError("task_step is callable from compiled code only")


def task_observe(ks, st, i, prev_action, obs, info):  # pragma: no cover
    """The task's observation kernel of row ``i`` (compiled code only)."""
    raise NotImplementedError("task_observe is callable from compiled code only")


# (compiled as calls: numba 0.68 mis-compiles inline="always" overloads nested in inlined code; see
# nms_gym.body.interface)
@overload(task_step)
def _ov_task_step(ks, st, i, action, prev_action, steps, terms):
    k = _kernels_of(ks)
    if k is None:
        return None
    fn = k.step

    def impl(ks, st, i, action, prev_action, steps, terms):
        return fn(ks, st, i, action, prev_action, steps, terms)

    return impl


@overload(task_observe)
def _ov_task_observe(ks, st, i, prev_action, obs, info):
    k = _kernels_of(ks)
    if k is None:
        return None
    fn = k.observe

    def impl(ks, st, i, prev_action, obs, info):
        fn(ks, st, i, prev_action, obs, info)

    return impl


# ---- the task class ----------------------------------------------------------------------------------------------
class Task(abc.ABC):
    """Base class of the tasks. A subclass sets the class attributes and implements the abstract methods.

    Class attributes:
        name: registry name (``nms_gym.tasks.TASKS``).
        Params: the frozen parameter dataclass (a :class:`~nms_gym._config.TomlParams`): ``params.replace(**changes)``
            returns a validated copy (unknown keys are errors naming the key). :meth:`default_params` gives the
            task's defaults (by default ``Params.default()``, its packaged TOML).
        observations: the observation table (an instance may set its own, e.g. one sized by its network).
        infos: the info-only table (default none).
        reward_terms: the reward terms' names (also their ``info`` keys), in summation order.
        kernels: the compiled step and observation kernels of one row (:class:`TaskKernels`), registered for the
            class of the instances' ``kernel_state`` by :func:`~nms_gym.tasks.register_task`.
        terminations: the task's own termination reasons (``info["termination"]`` names them).
        upper_controller: the upper controller the task needs (e.g. ``"bg"`` for deep-brain stimulation), or None
            (any: the env's ``upper_controller`` argument chooses; see :mod:`nms_gym.upper`).
        upper_inputs: what the agent's action drives in the upper controller when the task says so (``"dbs"``: the
            STN stimulator; the task then observes and scores the controller's outputs itself, through
            :meth:`take_upper_outputs`); None = the CPG command of :class:`CommandMap`, or under the basal ganglia the
            cortical drive, and the controller's observations are appended to the task's.

    Args:
        params: the task's parameters.
        loop: the closed loop it runs on (built by the engine from :meth:`loop_config`, with impairment body
            parameters applied).
        n: number of environment rows.
        control_dt: control period (s).
        episode_steps: the expected episode length in control steps (None = unknown), e.g. to size traces.

    Attributes set here: ``params``, ``loop``, ``n``, ``control_dt``, ``command`` (the :class:`CommandMap`),
    ``kernel_state`` (the :class:`~nms_gym._structs.KernelStruct` the compiled hooks receive, of the class
    ``kernel_state_class``; its arrays are updated in place, never rebound).
    """

    name: ClassVar[str]
    Params: ClassVar[type]
    observations: ClassVar[tuple[ObsEntry, ...]]
    infos: ClassVar[tuple[InfoEntry, ...]] = ()
    reward_terms: ClassVar[tuple[str, ...]]
    terminations: ClassVar[tuple[str, ...]] = ()
    kernels: ClassVar[TaskKernels]
    kernel_state_class: ClassVar[type[KernelStruct]]
    upper_controller: ClassVar[str | None] = None
    upper_inputs: ClassVar[str | None] = None

    def __init__(self, params: Any, loop: ClosedLoop, n: int, control_dt: float, episode_steps: int | None = None):
        self.params = params
        self.loop = loop
        self.n = n
        self.control_dt = control_dt
        self.episode_steps = episode_steps
        self.command = CommandMap(self.command_mode(), loop)
        self.kernel_state: Any = None

    # -- what the engine asks before building the loop --------------------------------------------------------------
    @classmethod
    def default_params(cls) -> Any:
        """The task's default parameters (``Params.default()``; a task version with its own file overrides this)."""
        return cls.Params.default()

    @classmethod
    def loop_config(cls, params: Any) -> LoopConfig:
        """The network (CPG table, body options) the task runs on: by default the one its parameters name
        (``params.network``, :meth:`~nms_gym.loop.LoopConfig.named`)."""
        return LoopConfig.named(params.network)

    def command_mode(self) -> str:
        """The :class:`CommandMap` mode (default ``"shared"``; tasks with a ``command_mode`` parameter use it)."""
        return getattr(self.params, "command_mode", "shared")

    # -- per episode ---------------------------------------------------------------------------------------------
    @abc.abstractmethod
    def reset_rows(self, rows: np.ndarray, rngs: list[np.random.Generator], state: LoopState) -> None:
        """Start episodes in ``rows``: perturb their initial body state in ``state`` (already at the loop's initial
        state) and draw the task's per-episode values, all from ``rngs`` (one generator per row, in order)."""

    step_capacity: int = 2**62
    """Largest step count the task can take without :meth:`before_step` (e.g. the length of a trace)."""

    def before_step(self, max_steps: int) -> None:  # noqa: B027 (an optional hook: not abstract)
        """Called before a step whose largest step count, ``max_steps``, exceeds :attr:`step_capacity` (e.g. to
        grow a trace in time, and raise the capacity); default nothing."""

    def prepare_step(self, state: LoopState) -> None:  # noqa: B027 (an optional hook: not abstract)
        """Called after the loop's control step, before the step kernel (e.g. to evaluate per-row quantities in the
        loop's threads); default nothing."""

    def aid_levels(self) -> np.ndarray | None:
        """(n,) the rows' equilibrium-aid levels (an array the engine writes a reset's ``aid`` into and copies into
        the loop's aid gain), or None (default: the task has no per-row aid; the network's aid acts as it is)."""
        return None

    def activity(self) -> np.ndarray:
        """(n,) normalised movement activity in [0, 1] (what a resting tremor is gated by); default 0."""
        return np.zeros(self.n)

    def take_upper_outputs(self, outputs: dict[str, np.ndarray]) -> None:  # noqa: B027 (optional hook)
        """Called each control step before the task's step kernel with the upper controller's outputs (arrays with a
        leading axis n, e.g. the BG's ``beta_power``), for tasks that score them; default nothing."""

    def episode_metrics(self, row: int, steps: int) -> dict[str, float]:
        """Metrics of ``row``'s episode so far (``steps`` control steps), put in the last info as ``clinical_*``;
        default none."""
        return {}


def reward_total(terms: dict[str, np.ndarray], names: Sequence[str]) -> np.ndarray:
    """The reward: the plain sum of the terms in ``names`` order (the compiled kernels sum in the same order)."""
    total = np.asarray(terms[names[0]], dtype=np.float64).copy()
    for k in names[1:]:
        total = total + terms[k]
    return total
