"""``nms_gym/HipSwing-v0`` and its variants: the seed paper's closed loop as a Gymnasium environment."""

from __future__ import annotations

import logging
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import spec
from .core import EngineConfig, HipSwingEngine

CONTROL_DT = 0.02  # s, default control period (50 Hz)


def _failure(time_s: float) -> str:
    return f"non-finite state at t = {time_s:.4f} s (integrator diverged)"


class HipSwingEnv(gym.Env):
    r"""The seed paper's neuro-musculoskeletal hip swing, with the agent as the upper (basal-ganglia/MLR) controller.

    ## Description
    A right-hip central pattern generator (Rowat–Selverston rhythm generator → pattern formation → motoneurons,
    Nassour et al. 2014) excites R Iliopsoas (flexor motoneuron) and R Glutei (extensor motoneuron) of van den
    Bogert's gait2de model (9 DOF, 16 Hill-type muscles, 75 kg, 1.8 m) with the trunk held at (0, 1 m, 0 rad).
    Sensory neurons read the hip angle and inhibit their motoneuron (articular reflex), softly limiting the swing to
    about ±0.5 rad; the knee swings freely. Neural and body states are integrated together by one fixed-step ROS2
    scheme (1 ms substeps by default). Each control step the agent chooses the descending command of the CPG —
    injected current i_inj, slow conductance σs (the frequency knob), PF gain α_MLR and PF threshold shift θ_MLR —
    and must make the hip swing with a target period and amplitude that are drawn per episode and may change once
    mid-episode. Parkinson's disease impairments (``impairments=``) perturb the command, the motoneuron → muscle
    path, the sensory path or the body (see ``nms_gym.impairments``).

    ## Action Space
    ``Box(-1, 1, (4,), float32)``, mapped affinely (and clipped) to physical commands held for the control step;
    the physical values are in ``info["command"]`` (after impairments: ``info["effective_command"]``):

    | index | action | unit | value at -1 | value at +1 |
    |---|---|---|---|---|
    | 0 | i_inj (+ to the flexor, − to the extensor half-centre) | 1 (current units) | -4 | 4 |
    | 1 | σs | 1 | 6 | 25 |
    | 2 | α_MLR | 1 | 0 | 2 |
    | 3 | θ_MLR | 1 (V units) | -4 | 4 |

    The paper's constant command (i_inj 0, σs 10, α_MLR 1, θ_MLR 0) is action ``[0, -0.5789, 0, 0]``. The agent
    sets i_inj directly each step, so it may produce the paper's sinusoidal i_inj itself.

    ## Observation Space
    ``Box(low, high, (28,), float32)`` with finite bounds; each entry is a physical quantity divided by a fixed
    scale and clipped. Signs: hip + = flexion, knee + = hyperextension (flexion negative), ankle + = dorsiflexion.

    | index | observation | physical unit | scale | bounds |
    |---|---|---|---|---|
    | 0–2 | hip, knee, ankle angle of the driven leg | rad | π | [-1, 1] |
    | 3–5 | their angular velocities | rad/s | 10 | [-5, 5] |
    | 6–9 | RG states V_F, q_F, V_E, q_E | 1 | 10, 100, 10, 100 | [-3, 3] |
    | 10–13 | PF_F, PF_E, MN_F, MN_E | 1 | 1 | [0, 1] |
    | 14–15 | active state of Iliopsoas, Glutei | 1 | 1 | [0, 1] |
    | 16–17 | CE length of Iliopsoas, Glutei | Lceopt | 1 | [0, 3] |
    | 18–19 | muscle force of Iliopsoas, Glutei | Fmax | 1 | [-0.1, 2] |
    | 20–21 | target period, target peak-to-peak amplitude | s, rad | 2, 1 | [0, 2] |
    | 22–23 | current period estimate (0 while unknown), amplitude estimate | s, rad | 2, 1 | [0, 2] |
    | 24–27 | previous normalised action | 1 | 1 | [-1, 1] |

    ``nms_gym.envs.spec.OBSERVATIONS`` is the machine-readable form of this table.

    ## Rewards
    The sum, in this order, of (weights from ``nms_gym/envs/hip_swing_task.toml`` or ``task=``; each term is in
    ``info``): ``reward_period = -w_period·min(|P_est − P*|/P*, 1)`` (1 until a period has been measured),
    ``reward_amplitude = -w_amplitude·min(|A_est − A*|/A*, 1)``, ``reward_effort = -w_effort·mean(u²)`` over the
    two driven muscles, ``reward_smooth = -w_smooth·mean((a_t − a_{t−1})²)/4``. P_est is the time between the last
    two upward crossings of the hip angle through its running mean, A_est the peak-to-peak hip angle over the last
    measured period (the target period until one is measured). The reward lies in [-(w_period + w_amplitude + w_effort + w_smooth), 0].

    ## Starting State
    Legs hanging (hip 0, knee −0.1 rad, ankle 0) plus uniform noise of ±``initial_noise`` rad on the driven hip and
    knee, muscles in isometric equilibrium at zero activation, CPG at rest; a ±1 start pulse (80 ms) desynchronises
    the flexor and extensor half-centres. Targets P* ∈ [0.9, 1.6] s and A* ∈ [0.6, 1.0] rad are drawn; with
    probability 0.5 they are redrawn once at a time in [8, 12] s. All randomness comes from ``reset(seed=...)``.

    ## Episode End
    ``truncated`` by the registration's ``max_episode_steps`` (1000 steps = 20 s at the default control period).
    ``terminated`` only on numerical failure, with ``info["failure"]`` naming it. At the last step (and on failure)
    ``info`` also holds the clinical metrics of the episode as ``clinical_<name>`` (see ``nms_gym.metrics``).

    ## Arguments
    | argument | default | meaning |
    |---|---|---|
    | ``control_dt`` | 0.02 | control period (s); a multiple of the substep |
    | ``substep`` | None | integrator substep (s); None = the loop file's 1 ms (2 ms is ~2x faster, 0.02 rad less accurate) |
    | ``impairments`` | None | PD profile name (``"mild"``, ``"moderate"``, ``"severe"``, ``"tremor"`` …), a path, or a list |
    | ``task`` | None | overrides of the task parameters, e.g. ``{"w_effort": 0.0, "period_range": [1.0, 1.2]}`` |
    | ``initial_noise`` | 0.05 | rad, half-width of the initial hip/knee perturbation |
    | ``episode_steps`` | 1000 | the episode length the env assumes when it puts the clinical metrics in the last step's ``info`` (registered equal to ``max_episode_steps``; truncation itself is done by Gymnasium's ``TimeLimit``, so pass both to change the length: ``gym.make(id, max_episode_steps=N, episode_steps=N)``); ``env.unwrapped.engine.episode_metrics(0)`` gives them at any time |
    | ``render_mode`` | None | ``"rgb_array"`` (480×480 uint8 stick figure) or ``"human"`` (a matplotlib window where a display exists; headless, the frames are kept in ``env.unwrapped.last_frame``) |

    ## Version History
    * v0: initial version (nms_gym 0.1).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"], "render_fps": round(1.0 / CONTROL_DT)}

    def __init__(
        self,
        control_dt: float = CONTROL_DT,
        substep: float | None = None,
        impairments: Any = None,
        task: dict | None = None,
        initial_noise: float = 0.05,
        episode_steps: int | None = None,
        render_mode: str | None = None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode: expected one of {self.metadata['render_modes']} or None, got {render_mode!r}"
            )
        self.render_mode = render_mode
        if episode_steps is not None and (not isinstance(episode_steps, int) or episode_steps < 1):
            raise ValueError(f"episode_steps: expected a positive integer or None, got {episode_steps!r}")
        self._cfg = EngineConfig(control_dt, substep, impairments, task, initial_noise, episode_steps)
        self._engine = HipSwingEngine(1, self._cfg)
        self.metadata = {**self.metadata, "render_fps": 1.0 / control_dt}
        self.action_space = spec.action_space()
        self.observation_space = spec.observation_space()
        self._renderer = None
        self._headless = False
        self.last_frame: np.ndarray | None = None

    @property
    def engine(self) -> HipSwingEngine:
        """The batched engine (n = 1) behind this env."""
        return self._engine

    @property
    def dt(self) -> float:
        """Control period (s)."""
        return self._cfg.control_dt

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._engine.reset_rows(np.array([0]), [self.np_random])
        return self._engine.observation()[0], self._engine.info_row(0)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (4,):
            raise ValueError(f"action: expected shape (4,), got {a.shape}")
        terms, reward, terminated = self._engine.advance(a[None, :])  # validates finiteness
        info = self._engine.info_row(0, terms)
        done = terminated.item(0)
        if done:
            info["failure"] = _failure(info["time"])
        max_steps = self._cfg.max_episode_steps
        if done or (max_steps is not None and self._engine.steps.item(0) >= max_steps):
            info.update({f"clinical_{k}": v for k, v in self._engine.episode_metrics(0).items()})
        if self.render_mode == "human":
            self.render()
        return self._engine.observation()[0], reward.item(0), done, False, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from ..render import StickFigureRenderer

            self._renderer = StickFigureRenderer(width=480, height=480)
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


class HipSwingVectorEnv(VectorEnv):
    """``num_envs`` hip-swing environments stepped in one call of the shared compiled loop.

    Same arguments as :class:`HipSwingEnv` plus ``num_envs`` and ``max_episode_steps`` (passed by
    ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`` from the registration); the vector env
    truncates its sub-envs itself at ``max_episode_steps`` (or ``episode_steps`` when only that is given). Autoreset mode
    ``SAME_STEP``: when a sub-env ends, the returned observation is already the first of its next episode, and the
    last one is in ``info["final_obs"]`` (with ``info["final_info"]``). ``reset(seed=s)`` seeds sub-env ``i`` with
    ``s + i``, so the batch is bit-for-bit equal to ``num_envs`` single envs reset with those seeds.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        control_dt: float = CONTROL_DT,
        substep: float | None = None,
        impairments: Any = None,
        task: dict | None = None,
        initial_noise: float = 0.05,
        max_episode_steps: int | None = None,
        episode_steps: int | None = None,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError("render_mode: the vector env does not render; render a single HipSwingEnv instead")
        if max_episode_steps is None:  # the vector env truncates itself; episode_steps is the single env's twin
            max_episode_steps = episode_steps
        if max_episode_steps is not None and (not isinstance(max_episode_steps, int) or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps: expected a positive integer or None, got {max_episode_steps!r}")
        self._cfg = EngineConfig(control_dt, substep, impairments, task, initial_noise, max_episode_steps)
        self._engine = HipSwingEngine(num_envs, self._cfg)
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.single_action_space = spec.action_space()
        self.single_observation_space = spec.observation_space()
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.metadata = {**self.metadata, "render_fps": 1.0 / control_dt}
        self.render_mode = None
        self._rngs: list[np.random.Generator] | None = None

    @property
    def engine(self) -> HipSwingEngine:
        """The batched engine behind this vector env."""
        return self._engine

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int | np.integer):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            if len(seed) != self.num_envs:
                raise ValueError(f"seed: expected {self.num_envs} seeds, got {len(seed)}")
            seeds = list(seed)
        if self._rngs is None:
            self._rngs = [gym.utils.seeding.np_random(s)[0] for s in seeds]
        else:
            for i, s in enumerate(seeds):
                if s is not None:
                    self._rngs[i] = gym.utils.seeding.np_random(s)[0]
        rows = np.arange(self.num_envs)
        self._engine.reset_rows(rows, self._rngs)
        return self._engine.observation(), self._engine.info()

    def step(self, actions: np.ndarray):
        if self._rngs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        actions = np.asarray(actions, dtype=np.float64)
        eng = self._engine
        terms, reward, terminated, info = eng.step(actions)
        truncated = np.zeros(self.num_envs, dtype=bool)
        if self.max_episode_steps is not None:
            truncated = (eng.steps >= self.max_episode_steps) & ~terminated
        done = terminated | truncated
        obs = eng.observation()
        if np.any(done):
            rows = np.flatnonzero(done)
            final_obs = np.empty(self.num_envs, dtype=object)
            final_info = np.empty(self.num_envs, dtype=object)
            for i in rows:
                fi = eng.info_row(i, terms)
                if terminated[i]:
                    fi["failure"] = _failure(fi["time"])
                fi.update({f"clinical_{k}": v for k, v in eng.episode_metrics(i).items()})
                final_obs[i] = obs[i].copy()
                final_info[i] = fi
            eng.reset_rows(rows, [self._rngs[i] for i in rows])
            obs = eng.observation()
            fresh = eng.info()
            for k, v in fresh.items():
                info[k][rows] = v[rows]
            info["final_obs"] = final_obs
            info["_final_obs"] = done.copy()
            info["final_info"] = final_info
            info["_final_info"] = done.copy()
        return obs, reward, terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        pass
