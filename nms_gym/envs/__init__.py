"""Gymnasium environments of nms_gym (registered by ``import nms_gym``): the generic adapters, the task classes that
carry each task's documentation, and the registration.

The env classes are imported on first use (PEP 562 ``__getattr__``): registering the ids needs only
:mod:`.registration` (entry points are strings), so ``import nms_gym`` or ``import nms_gym.body`` does not pull in
the engine, the tasks and SciPy.
"""

from __future__ import annotations

import importlib
from typing import Any

from .registration import ENV_VARIANTS, EPISODE_STEPS, register_envs

_LAZY = {
    "EpisodeMetrics": ".adapters",
    "NmsEnv": ".adapters",
    "NmsVectorEnv": ".adapters",
    "DBSEnv": ".dbs",
    "DBSVectorEnv": ".dbs",
    "HipSwingEnv": ".hip_swing",
    "HipSwingV1Env": ".hip_swing",
    "HipSwingV1VectorEnv": ".hip_swing",
    "HipSwingVectorEnv": ".hip_swing",
    "WalkEnv": ".walk",
    "WalkVectorEnv": ".walk",
}

__all__ = ["ENV_VARIANTS", "EPISODE_STEPS", "register_envs", *_LAZY]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
