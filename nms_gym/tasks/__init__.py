"""Tasks: what the upper controller (the agent) is asked to do, and how it is scored.

Each task is one module with its parameter TOML beside it (the interface: :mod:`nms_gym.tasks.base`):

================  ==================================================================================================
name              task
================  ==================================================================================================
``hip_swing_v1``  track a target swing period and amplitude of the driven hip (:mod:`nms_gym.tasks.hip_swing`) on
                  the v1 network: no ground, SN-limited swing, θ_MLR balance (``nms_gym/HipSwing-v1``)
``hip_swing``     the same task on the v0 network, whose toe strikes the ground (``nms_gym/HipSwing-v0``)
``dbs``           closed-loop deep-brain stimulation of the basal ganglia that drive the v1 hip swing
                  (:mod:`nms_gym.tasks.dbs`, ``nms_gym/DBS-v1``)
``walk``          walk at a target speed on the free body with the walking network, needing little aid
                  (:mod:`nms_gym.tasks.walk`, ``nms_gym/Walk-v0``)
================  ==================================================================================================

:data:`TASKS` maps the names to the classes; :func:`register_task` adds one (the engine then builds it by name).
"""

from __future__ import annotations

from .base import (
    COMMAND_MODES,
    FIRST_TASK_CODE,
    NUMERICAL_FAILURE,
    CommandMap,
    InfoEntry,
    ObsEntry,
    Task,
    TaskKernels,
    check_tables,
    field_index,
    map_actions,
    markdown_info_table,
    markdown_observation_table,
    observation_bounds,
    register_task_kernels,
    reward_total,
    task_observe,
    task_step,
)
from .dbs import DBSParams, DBSTask
from .hip_swing import HipSwingParams, HipSwingTask, HipSwingV1Task
from .walk import WalkParams, WalkTask

TASKS: dict[str, type[Task]] = {}
"""Registry: task name → class."""


def register_task(cls: type[Task]) -> type[Task]:
    """Register a :class:`Task` subclass under its ``name`` (usable as a class decorator), and its ``kernels`` for its
    ``kernel_state_class`` (:func:`register_task_kernels`); its class-level tables are checked for duplicates."""
    if not (isinstance(cls, type) and issubclass(cls, Task)):
        raise TypeError(f"register_task: expected a Task subclass, got {cls!r}")
    if not getattr(cls, "name", ""):
        raise ValueError(f"register_task: {cls.__name__} has no name")
    for attr in ("kernels", "kernel_state_class"):
        if not hasattr(cls, attr):
            raise ValueError(f"register_task: {cls.__name__} has no {attr} (see nms_gym.tasks.base)")
    check_tables(cls.__name__, getattr(cls, "observations", ()), cls.infos)
    register_task_kernels(cls.kernel_state_class, cls.kernels)
    TASKS[cls.name] = cls
    return cls


register_task(HipSwingTask)
register_task(HipSwingV1Task)
register_task(DBSTask)
register_task(WalkTask)

__all__ = [
    "COMMAND_MODES",
    "FIRST_TASK_CODE",
    "NUMERICAL_FAILURE",
    "TASKS",
    "CommandMap",
    "DBSParams",
    "DBSTask",
    "HipSwingParams",
    "HipSwingTask",
    "HipSwingV1Task",
    "InfoEntry",
    "ObsEntry",
    "Task",
    "TaskKernels",
    "WalkParams",
    "WalkTask",
    "check_tables",
    "field_index",
    "map_actions",
    "markdown_info_table",
    "markdown_observation_table",
    "observation_bounds",
    "register_task",
    "register_task_kernels",
    "reward_total",
    "task_observe",
    "task_step",
]
