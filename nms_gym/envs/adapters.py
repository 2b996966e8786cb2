"""The Gymnasium adapters over the engine: one single env and one native vector env for every task.

They hold no task logic: the task (:mod:`nms_gym.tasks`) defines the spaces' contents, the reward and the info keys,
the engine (:mod:`nms_gym.engine`) advances the rows. An id is a registration of these classes (or of a subclass that
only adds a task's docstring) with keyword arguments (``nms_gym.envs.registration``).
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..engine import Engine, EngineConfig, RandomPushes
from ..tasks import observation_bounds

CONTROL_DT = 0.02  # s, default control period (50 Hz)


def _merge_task_params(task: dict | None, initial_noise: float | None) -> dict | None:
    if task is not None and not isinstance(task, Mapping):
        return task  # (not a mapping: the engine refuses it, naming ``task``)
    params = dict(task or {})
    if initial_noise is not None:
        params["initial_noise"] = initial_noise
    return params or None


def _observation_space(engine: Engine) -> spaces.Box:
    _, low, high = observation_bounds(engine.observations)
    return spaces.Box(low, high, (len(low),), np.float32)


def _action_space(engine: Engine) -> spaces.Box:
    return spaces.Box(-1.0, 1.0, (engine.action_dim,), np.float32)


def as_action(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``action`` as a float64 array of ``shape``, or a ``ValueError`` naming ``action``: only real numbers are
    actions (integer and floating arrays and array-likes; not booleans, complex numbers, strings, objects, mappings
    or ragged sequences). Finiteness is checked by the engine."""
    if isinstance(action, dict | str | bytes):
        raise ValueError(f"action: expected real numbers of shape {shape}, got a {type(action).__name__}")
    try:
        arr = np.asarray(action)
    except (TypeError, ValueError) as exc:  # ragged sequences
        raise ValueError(f"action: expected real numbers of shape {shape}, got {action!r} ({exc})") from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"action: expected real numbers of shape {shape}, got an array of dtype {arr.dtype}")
    if arr.shape != shape:
        raise ValueError(f"action: expected shape {shape}, got {arr.shape}")
    return arr.astype(np.float64, copy=False)


def _episode_end_info(engine: Engine, row: int, terminated: bool) -> dict[str, Any]:
    """Row ``row``'s episode end (:meth:`~nms_gym.engine.Engine.end_info`), its ``termination`` kept only when the
    episode terminated (a truncation is Gymnasium's ``truncated``, not a reason)."""
    end = engine.end_info(row)
    if not terminated:
        del end["termination"]
    return end


def _check_initial_noise(initial_noise: Any) -> None:
    if initial_noise is None:
        return
    ok = isinstance(initial_noise, int | float | np.floating | np.integer) and not isinstance(initial_noise, bool)
    if not (ok and np.isfinite(initial_noise) and initial_noise >= 0):
        raise ValueError(f"initial_noise: expected a non-negative angle in rad, got {initial_noise!r}")


class NmsEnv(gym.Env):
    """One environment of a task (``task_name``); the task's docstring subclass documents the spaces.

    Args:
        task_name: a registered task (``nms_gym.tasks.TASKS``).
        control_dt: control period (s); a multiple of the integrator substep.
        substep: integrator substep (s); None = the network file's.
        impairments: a PD profile name, a path or a list (``nms_gym.impairments.build_impairments``).
        task: overrides of the task's parameters (its TOML's keys).
        initial_noise: rad, half-width of the initial perturbation (the task's ``initial_noise``); None = the
            task file's.
        episode_steps: the episode length after which the env puts the episode metrics into the step's info (the
            registrations pass their ``max_episode_steps``, 1000). Truncation is Gymnasium's ``TimeLimit``'s, which an
            env cannot see: under another limit, wrap the env in :class:`EpisodeMetrics` (any limit), or pass
            ``episode_steps=N`` with ``max_episode_steps=N``.
        render_mode: ``"rgb_array"`` or ``"human"``.
        upper_controller: ``"agent"`` (the action is the CPG command) or ``"bg"`` (the basal ganglia in between, the
            action the cortical drive; :mod:`nms_gym.upper`); None = the task's own.
        dopamine: the basal ganglia's dopamine level in [0, 1] (with ``"bg"``); None = the task's or 1.
        pushes: random trunk pushes (:class:`~nms_gym.engine.RandomPushes`) or None.
        pd_calibration: the impairments' magnitude calibration (``nms_gym/impairments/calibrations``); None = the
            network's (the ``-PD-…-v2`` hip-swing ids pass ``"hip_swing_v1_grid"``).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"], "render_fps": round(1.0 / CONTROL_DT)}
    task_name: ClassVar[str] = ""
    render_follow: ClassVar[bool] = False  # the camera follows the hip (a free body that walks away)

    def __init__(
        self,
        task_name: str | None = None,
        control_dt: float = CONTROL_DT,
        substep: float | None = None,
        impairments: Any = None,
        task: dict | None = None,
        initial_noise: float | None = None,
        episode_steps: int | None = None,
        render_mode: str | None = None,
        upper_controller: str | None = None,
        dopamine: float | None = None,
        pushes: RandomPushes | None = None,
        pd_calibration: str | None = None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode: expected one of {self.metadata['render_modes']} or None, got {render_mode!r}"
            )
        self.render_mode = render_mode
        _check_initial_noise(initial_noise)
        name = task_name or type(self).task_name
        self._cfg = EngineConfig(name, control_dt, substep, impairments, _merge_task_params(task, initial_noise),
                                 episode_steps, upper_controller, dopamine, pushes, pd_calibration)  # fmt: skip
        self._engine = Engine(1, self._cfg)
        self.metadata = {**self.metadata, "render_fps": 1.0 / control_dt}
        self.action_space = _action_space(self._engine)
        self.observation_space = _observation_space(self._engine)
        self._renderer = None
        self._headless = False
        self.last_frame: np.ndarray | None = None
        self.episode_steps = episode_steps
        """The step whose info carries the episode metrics (None: only a termination's; :class:`EpisodeMetrics` sets
        None and adds them at the truncation it sees)."""
        self._warned_past_end = False
        self._was_reset = False

    @property
    def engine(self) -> Engine:
        """The batched engine (n = 1) behind this env."""
        return self._engine

    @property
    def dt(self) -> float:
        """Control period (s)."""
        return self._cfg.control_dt

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        options = dict(options or {})
        aid = options.pop("aid", None)
        if options:
            raise ValueError(f"options: unknown key(s) {sorted(options)}; the only option is 'aid' (tasks with an aid)")
        self._engine.reset_rows(np.array([0]), [self.np_random], aid=aid)
        self._was_reset = True
        return self._engine.observation()[0], self._engine.info_row(0)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if not self._was_reset:
            raise gym.error.ResetNeeded("step: call reset() before the first step (as the vector env requires)")
        a = as_action(action, self.action_space.shape)
        terms, reward, code = self._engine.advance(a[None, :])  # validates finiteness
        info = self._engine.info_row(0, terms)
        done = code.item(0) != 0
        end_step = self.episode_steps
        if done or (end_step is not None and self._engine.steps.item(0) == end_step):
            info.update(self.episode_end_info(terminated=done))
        elif end_step is not None and not self._warned_past_end and self._engine.steps.item(0) > end_step:
            self._warned_past_end = True
            warnings.warn(f"the episode went on past episode_steps = {end_step}, whose step carried the episode "
                          "metrics: under a longer TimeLimit wrap the env in nms_gym.envs.EpisodeMetrics (any limit) "
                          "or pass episode_steps equal to max_episode_steps", stacklevel=2)  # fmt: skip
        if self.render_mode == "human":
            self.render()
        return self._engine.observation()[0], reward.item(0), done, False, info

    def episode_end_info(self, terminated: bool) -> dict[str, Any]:
        """What the last info of an episode adds (:meth:`~nms_gym.engine.Engine.end_info`): the episode metrics as
        ``clinical_<name>``, and, when it ``terminated``, ``termination`` (the reason) and ``failure`` where there is
        one."""
        return _episode_end_info(self._engine, 0, terminated)

    def set_next_aid(self, aid: float) -> None:
        """The equilibrium aid's level (in [0, 1]) of the next episodes (from the next reset on; a curriculum's
        level). Only tasks on a network with an aid."""
        self._engine.set_next_aid(np.array([0]), aid)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from ..render import StickFigureRenderer

            self._renderer = StickFigureRenderer(width=480, height=480, follow=self.render_follow)
        stick, act = self._engine.body_stick(0)
        frame = self._renderer.render(stick, act)
        self.last_frame = frame
        if self.render_mode == "human":
            if not self._headless:
                try:
                    self._renderer.show(frame)
                except RuntimeError as exc:  # no display here: keep the frames, say so once (not a warning)
                    self._headless = True
                    logging.getLogger("nms_gym").info("human rendering disabled: %s", exc)
            return None
        return frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class EpisodeMetrics(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Puts the episode metrics (``clinical_<name>``) into the info of the step that ends an episode — terminated, or
    truncated by any ``TimeLimit`` inside this wrapper — as Gymnasium's ``RecordEpisodeStatistics`` does for the
    return: ``EpisodeMetrics(gym.make(id, max_episode_steps=N))``. The env then leaves its own ``episode_steps``
    (set to None); a termination's info it completes itself.

    Args:
        env: an env whose ``unwrapped`` is a :class:`NmsEnv`.
    """

    def __init__(self, env: gym.Env):
        if not isinstance(env.unwrapped, NmsEnv):
            raise TypeError(f"env: expected an nms_gym env, got {type(env.unwrapped).__name__}")
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        env.unwrapped.episode_steps = None

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if truncated and not terminated:
            info = {**info, **self.env.unwrapped.episode_end_info(terminated=False)}
        return obs, reward, terminated, truncated, info


def _autoreset_mode(mode: Any) -> AutoresetMode:
    if isinstance(mode, AutoresetMode):
        return mode
    key = mode.replace("_", "").lower() if isinstance(mode, str) else None
    for m in AutoresetMode:
        if key in (m.value.lower(), m.name.replace("_", "").lower()):
            return m
    raise ValueError(f"autoreset_mode: expected one of {[m.name for m in AutoresetMode]}, got {mode!r}")


class NmsVectorEnv(VectorEnv):
    """``num_envs`` environments of a task stepped in one call of the shared compiled engine, in Gymnasium's
    vector conventions.

    Same arguments as :class:`NmsEnv` plus ``num_envs``, ``max_episode_steps`` (passed by
    ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`` from the registration; the vector env
    truncates its sub-envs itself, at ``episode_steps`` when only that is given) and ``autoreset_mode``
    (``gymnasium.vector.AutoresetMode`` or its name; also ``self.autoreset_mode`` and ``metadata``), as Gymnasium's
    ``SyncVectorEnv`` does it, which this env equals bit for bit (tested):

    * ``NEXT_STEP`` (default, Gymnasium's): a sub-env that ends returns its last observation and info (with the
      episode metrics); the next ``step`` resets it instead of stepping it and returns the first observation of its
      new episode, reward 0, not terminated, not truncated, and the reset info;
    * ``SAME_STEP``: a sub-env that ends is reset in the same step; the observation and info are the new episode's,
      and ``info["final_obs"]`` (object array) / ``info["final_info"]`` (a dict of arrays with ``_key`` masks) hold
      the last ones;
    * ``DISABLED``: ended sub-envs must be reset with ``reset(options={"reset_mask": mask})`` before they step.

    Infos are Gymnasium's layout: a dict of arrays with a boolean ``_key`` mask per key (the rows that have it).
    ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (a list gives one seed per sub-env), so the batch is bit for
    bit the same as ``num_envs`` single envs reset with those seeds; ``options={"reset_mask": mask}`` resets only the
    selected sub-envs.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}
    task_name: ClassVar[str] = ""

    def __init__(
        self,
        num_envs: int = 1,
        task_name: str | None = None,
        control_dt: float = CONTROL_DT,
        substep: float | None = None,
        impairments: Any = None,
        task: dict | None = None,
        initial_noise: float | None = None,
        max_episode_steps: int | None = None,
        episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        upper_controller: str | None = None,
        dopamine: float | None = None,
        pushes: RandomPushes | None = None,
        pd_calibration: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError("render_mode: the vector env does not render; render a single env instead")
        if max_episode_steps is None:  # the vector env truncates itself; episode_steps is the single env's twin
            max_episode_steps = episode_steps
        if max_episode_steps is not None and (not isinstance(max_episode_steps, int) or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps: expected a positive integer or None, got {max_episode_steps!r}")
        _check_initial_noise(initial_noise)
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        name = task_name or type(self).task_name
        self._cfg = EngineConfig(name, control_dt, substep, impairments, _merge_task_params(task, initial_noise),
                                 max_episode_steps, upper_controller, dopamine, pushes, pd_calibration)  # fmt: skip
        self._engine = Engine(num_envs, self._cfg)
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.single_action_space = _action_space(self._engine)
        self.single_observation_space = _observation_space(self._engine)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.metadata = {**self.metadata, "render_fps": 1.0 / control_dt, "autoreset_mode": self.autoreset_mode}
        self.render_mode = None
        self._rngs: list[np.random.Generator] = [gym.utils.seeding.np_random(None)[0] for _ in range(num_envs)]
        self._unreset = np.ones(num_envs, dtype=bool)  # rows never reset
        self._mask_names: dict[str, str] = {}  # info key -> its mask's key ("_" + key), built once
        self._any_unreset = True  # whether _unreset may still hold a True (step checks it once, then clears this)
        self._all = np.ones(num_envs, dtype=bool)  # read-only row masks: every row, no row
        self._none = np.zeros(num_envs, dtype=bool)
        self._all.flags.writeable = self._none.flags.writeable = False
        self._ended = np.zeros(num_envs, dtype=bool)  # rows whose episode ended at the last step
        self._terms = self._engine.task.reward_terms

    @property
    def engine(self) -> Engine:
        """The batched engine behind this vector env."""
        return self._engine

    # ------------------------------------------------------------------------------------------------------------
    def _masked(self, info: dict[str, np.ndarray], mask: np.ndarray, out: dict | None = None) -> dict[str, Any]:
        """``info`` (arrays over all rows, fresh copies that this call may modify) in Gymnasium's layout for the rows
        in ``mask``: the other rows' values are zero (as ``VectorEnv._add_info`` leaves them) and every key gets its
        ``_key`` mask (each its own array: the rows of one allocation)."""
        out = {} if out is None else out
        masks = np.repeat(mask[None, :], len(info), axis=0)
        names = self._mask_names
        if not mask.all():
            others = ~mask
            for v in info.values():
                v[others] = 0
        for j, (k, v) in enumerate(info.items()):
            out[k] = v
            try:
                out[names[k]] = masks[j]
            except KeyError:
                out[names.setdefault(k, f"_{k}")] = masks[j]
        return out

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        aid = options.pop("aid", None)
        if options:
            raise ValueError(f"options: unknown key(s) {sorted(options)}; the options are 'reset_mask' and 'aid'")
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        elif not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (self.num_envs,)):
            raise ValueError(f"options['reset_mask']: expected a bool array of shape ({self.num_envs},), got {mask!r}")
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        elif isinstance(seed, list | tuple) and len(seed) == self.num_envs:
            seeds = list(seed)
        else:
            raise ValueError(f"seed: expected None, an int or {self.num_envs} seeds, got {seed!r}")
        rows = np.flatnonzero(mask)
        if aid is not None and not (np.ndim(aid) == 0 or np.shape(aid) == (self.num_envs,)):
            raise ValueError(f"options['aid']: expected a level in [0, 1] or {self.num_envs} of them, got {aid!r}")
        for i in rows:
            if seeds[i] is not None or self._unreset[i]:
                self._rngs[i] = gym.utils.seeding.np_random(seeds[i])[0]
        row_aid = aid if aid is None or np.ndim(aid) == 0 else np.asarray(aid)[rows]  # (one per sub-env: the reset's)
        self._engine.reset_rows(rows, [self._rngs[i] for i in rows], aid=row_aid)
        self._unreset[rows] = False
        self._ended[rows] = False
        return self._engine.observation(), self._masked(self._engine.info(), mask)

    def step(self, actions: np.ndarray):
        if self._any_unreset:
            if self._unreset.any():
                raise gym.error.ResetNeeded(f"sub-env(s) {np.flatnonzero(self._unreset).tolist()} were never reset")
            self._any_unreset = False
        mode = self.autoreset_mode
        prev = self._ended
        any_prev = bool(prev.any())
        if mode == AutoresetMode.DISABLED and any_prev:
            raise gym.error.ResetNeeded(
                f"sub-env(s) {np.flatnonzero(prev).tolist()} ended (autoreset_mode DISABLED): reset them with "
                "reset(options={'reset_mask': mask}) before stepping"
            )
        eng = self._engine
        terms, reward, code = eng.advance(as_action(actions, self.action_space.shape))
        reward = reward.copy()
        terminated = code != 0
        truncated = np.zeros(self.num_envs, dtype=bool)
        if self.max_episode_steps is not None:
            truncated = (eng.steps >= self.max_episode_steps) & ~terminated
        any_restart = any_prev and mode == AutoresetMode.NEXT_STEP
        restart = prev if any_restart else self._none
        if any_restart:  # these rows are reset instead of stepped (their advance is discarded)
            reward[restart] = 0.0
            terminated[restart] = False
            truncated[restart] = False
        done = terminated | truncated
        ending = np.flatnonzero(done) if done.any() else ()
        extras = {}
        for i in ending:  # the episode's end: termination reason, failure message, episode metrics
            extras[i] = _episode_end_info(eng, i, bool(terminated[i]))
        final: dict[str, Any] = {}
        if mode == AutoresetMode.SAME_STEP:
            for i in ending:  # (Gymnasium's own layout: final_obs an object array, final_info a dict of arrays)
                fi = eng.info_row(i, terms)
                fi.update(extras[i])
                final = self._add_info(final, {"final_obs": eng.obs[i].copy(), "final_info": fi}, i)
            restart = done
            any_restart = len(ending) > 0
        if any_restart:
            rows = np.flatnonzero(restart)
            eng.reset_rows(rows, [self._rngs[i] for i in rows])
        full = eng.info(terms)
        terms_info = {k: full.pop(k) for k in self._terms}
        info = self._masked(full, self._all)
        stepped = ~restart if any_restart else self._all
        if not any_restart or stepped.any():  # (a key that no row has is absent, as in Gymnasium's layout)
            self._masked(terms_info, stepped, info)
        if mode != AutoresetMode.SAME_STEP:
            for i in ending:
                info = self._add_info(info, extras[i], i)
        info.update(final)
        self._ended = done if mode != AutoresetMode.SAME_STEP else np.zeros(self.num_envs, dtype=bool)
        return eng.observation(), reward, terminated, truncated, info

    def set_next_aid(self, aid: Any) -> None:
        """The equilibrium aid's level (in [0, 1]; one, or one per sub-env) of every sub-env's next episodes, from its
        next reset or autoreset on (a curriculum's level; episodes in progress keep theirs)."""
        self._engine.set_next_aid(np.arange(self.num_envs), aid)

    def close_extras(self, **kwargs: Any) -> None:
        pass
