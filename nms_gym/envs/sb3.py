"""A stable-baselines3 ``VecEnv`` over the native batched env (``pip install 'nms_gym[train]'``).

>>> import gymnasium as gym
>>> from nms_gym.envs.sb3 import SB3VecEnv
>>> venv = SB3VecEnv(gym.make_vec("nms_gym/HipSwing-v1", num_envs=8, vectorization_mode="vector_entry_point",
...                               autoreset_mode="SameStep"))              # doctest: +SKIP
>>> model = stable_baselines3.PPO("MlpPolicy", venv)                         # doctest: +SKIP

SB3 autoresets in the same step and expects ``infos[i]["terminal_observation"]`` and
``infos[i]["TimeLimit.truncated"]``; the native env's ``SAME_STEP`` autoreset maps onto that directly, so the
adapter needs a native vector env made with ``autoreset_mode="SameStep"`` (``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point", autoreset_mode="SameStep")``).

:class:`AidCurriculum` is the callback that anneals a walking env's equilibrium aid by success.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from .adapters import NmsVectorEnv


def _value(v: Any) -> Any:
    return v.copy() if isinstance(v, np.ndarray) else v.item() if isinstance(v, np.generic) else v


def _per_env(info: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """Gymnasium's vector info layout (arrays with ``_key`` masks) → one dict per env (SB3's layout)."""
    out: list[dict[str, Any]] = [{} for _ in range(n)]
    for k, v in info.items():
        if k.startswith("_") or k in ("final_obs", "final_info"):
            continue
        mask = info.get(f"_{k}")
        for i in range(n):
            if mask is None or mask[i]:
                out[i][k] = _per_env(v, n)[i] if isinstance(v, dict) else _value(v[i])
    return out


class SB3VecEnv(VecEnv):
    """Adapter: a native vector env (:class:`~nms_gym.envs.adapters.NmsVectorEnv`) →
    ``stable_baselines3.common.vec_env.VecEnv`` (no per-env processes)."""

    def __init__(self, venv: NmsVectorEnv):
        if not isinstance(venv, NmsVectorEnv):
            raise TypeError(f"venv: expected a native nms_gym vector env, got {type(venv).__name__}")
        if venv.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"venv: SB3 autoresets in the same step; make the native vector env with autoreset_mode='SameStep' "
                f"(got {venv.autoreset_mode.name})"
            )
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None
        self._seed: int | None = None

    def reset(self) -> np.ndarray:
        obs, _ = self.venv.reset(seed=self._seed)
        self._seed = None
        return obs

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed the next reset (sub-env ``i`` gets ``seed + i``)."""
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        infos = _per_env(info, self.num_envs)
        done = term | trunc
        if np.any(done):
            finals = _per_env(info["final_info"], self.num_envs)
            for i in np.flatnonzero(done):
                final = finals[i]
                final["terminal_observation"] = info["final_obs"][i]
                final["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                infos[i] = final
        return obs, rew.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.venv, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def get_images(self) -> list[np.ndarray]:  # pragma: no cover
        raise NotImplementedError("the batched env does not render; render a single HipSwingEnv")


class AidCurriculum(BaseCallback):
    """An SB3 callback that anneals the equilibrium aid of a walking env's training episodes by success.

    The curriculum: training starts at ``start``; over the episodes that end, a success is one that reaches the time
    limit without a fall (``TimeLimit.truncated`` and no ``termination``). After every ``window`` ended episodes,
    a success rate of at least ``promote`` lowers the aid by ``step`` (not below ``floor``), one below ``demote``
    raises it by ``step`` (not above ``start``), and the rate is counted afresh. A new level applies to each sub-env
    from its next (auto)reset on (:meth:`~nms_gym.envs.adapters.NmsVectorEnv.set_next_aid`). The level is logged as
    ``curriculum/aid`` and kept in :attr:`history` as (timestep, level, success rate).

    Args:
        start: the first level, in (0, 1]. step: the change per decision, > 0. floor: the lowest level, >= 0.
        promote, demote: success-rate thresholds, 0 <= demote < promote <= 1. window: episodes per decision, >= 1.
    """

    def __init__(self, start: float = 1.0, step: float = 0.1, floor: float = 0.0, promote: float = 0.8,
                 demote: float = 0.3, window: int = 16, verbose: int = 0):  # fmt: skip
        super().__init__(verbose)
        for name, v in (("start", start), ("step", step), ("floor", floor), ("promote", promote), ("demote", demote)):
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
                raise ValueError(f"AidCurriculum.{name}: expected a finite number, got {v!r}")
        if not (0.0 <= floor <= start <= 1.0 and step > 0 and 0.0 <= demote < promote <= 1.0):
            raise ValueError("AidCurriculum: expected 0 <= floor <= start <= 1, step > 0, 0 <= demote < promote <= 1")
        if not (isinstance(window, int) and window >= 1):
            raise ValueError(f"AidCurriculum.window: expected a positive integer, got {window!r}")
        self.start, self.step, self.floor = float(start), float(step), float(floor)
        self.promote, self.demote, self.window = float(promote), float(demote), window
        self.level = self.start
        self.history: list[tuple[int, float, float]] = []
        self._outcomes: list[bool] = []

    def _on_training_start(self) -> None:
        self.training_env.env_method("set_next_aid", self.level)
        self.history.append((self.num_timesteps, self.level, float("nan")))

    def _on_step(self) -> bool:
        for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
            if done:
                self._outcomes.append(bool(info.get("TimeLimit.truncated")) and "termination" not in info)
        if len(self._outcomes) >= self.window:
            rate = float(np.mean(self._outcomes))
            self._outcomes = []
            new = self.level
            if rate >= self.promote:
                new = max(self.floor, round(self.level - self.step, 10))
            elif rate < self.demote:
                new = min(self.start, round(self.level + self.step, 10))
            if new != self.level:
                self.level = new
                self.training_env.env_method("set_next_aid", new)
            self.history.append((self.num_timesteps, self.level, rate))
        self.logger.record("curriculum/aid", self.level)
        return True
