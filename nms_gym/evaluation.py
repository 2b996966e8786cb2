"""Evaluation of upper controllers (agents or baselines) on the envs, with the task and clinical metrics.

A *policy* is any callable mapping a batch of observations (n, n_obs) to a batch of normalised actions (n, A).
``evaluate_policy`` runs ``episodes`` episodes in parallel in the native batched env, each with its own seed
``seed + i``, and reports per-episode and aggregate numbers:

* ``return``: the sum of the task reward over the episode;
* hip-swing tasks: ``period_error`` / ``amplitude_error``, the mean relative tracking errors |P_est − P*|/P* and
  |A_est − A*|/A* over the steps after ``warmup_s`` (steps where no period has been measured yet count as error 1,
  as in the reward), and ``effort``, the mean over steps of the mean squared excitation of the two driven muscles;
* ``clinical_*``: the episode's metrics from the env's final info (:mod:`nms_gym.metrics`; for ``DBS-v0`` also the
  beta RMS, stimulation energy, amplitude and frequency).

Baselines (:func:`baselines`): on the hip-swing ids :func:`constant_policy` (the seed paper's fixed MLR command:
i_inj 0, σs 10, α_MLR 1, θ_MLR 0) and :func:`random_policy` (uniform random actions, seeded); on ``DBS-v0`` no
stimulation, continuous 130 Hz stimulation at amplitude 0.5 (clinical open-loop DBS) and random settings.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from .neural import CPGParams
from .neural.command import COMMAND_HIGH, COMMAND_LOW, neutral_command
from .tasks.hip_swing import METRICS_WARMUP_S

Policy = Callable[[np.ndarray], np.ndarray]


def neutral_action(dtype: type = np.float32) -> np.ndarray:
    """The normalised action (4,) of the paper's fixed MLR command (i_inj 0, σs 10, α_MLR 1, θ_MLR 0): the neutral
    command of the default cell (``nms_gym/neural/cpg.toml``), as ``dtype`` (float32: what an agent sends)."""
    command = neutral_command(CPGParams.default())
    return (2.0 * (command - COMMAND_LOW) / (COMMAND_HIGH - COMMAND_LOW) - 1.0).astype(dtype)


DBS_130HZ_ACTION = np.array([0.0, 0.3], dtype=np.float32)
"""``DBS-v0``'s action for continuous 130 Hz stimulation at amplitude 0.5 (the validation's setting, docs/bg):
amplitude 0 + (0 + 1) / 2 · 1 = 0.5, frequency (0.3 + 1) / 2 · 200 Hz = 130 Hz."""
NO_DBS_ACTION = np.array([-1.0, 0.3], dtype=np.float32)
"""``DBS-v0``'s action for no stimulation (amplitude 0)."""


def constant_policy(action: np.ndarray | None = None) -> Policy:
    """The same normalised action every step (default: the paper's fixed MLR command, :func:`neutral_action`)."""
    fixed = neutral_action() if action is None else np.asarray(action, dtype=np.float32)

    def policy(obs: np.ndarray) -> np.ndarray:
        return np.tile(fixed, (obs.shape[0], 1))

    return policy


def random_policy(seed: int = 0, action_dim: int = 4) -> Policy:
    """Uniform random normalised actions from a seeded generator."""
    rng = np.random.default_rng(seed)

    def policy(obs: np.ndarray) -> np.ndarray:
        return rng.uniform(-1.0, 1.0, (obs.shape[0], action_dim)).astype(np.float32)

    return policy


WALK_NEUTRAL_ACTION = np.array([0.0, -0.49894737, 0.0, 0.0], dtype=np.float32)
"""``Walk-v0``'s action (per command group) of the walking network's own command: i_inj 0, σs 10.76, α_MLR 1,
θ_MLR 0 (``nms_gym/loop/walk.toml``)."""
WALK_BEST_CONSTANT_ACTION = np.array([0.0, -0.55, -0.1, -0.25], dtype=np.float32)
"""``Walk-v0``'s best constant action at aid 0.25 of a 150-point grid (σs 8.4–13.4, α_MLR 0.8–1.2, θ_MLR −1…1;
``research/walk_env/constant_commands.py``): σs 9.78, α_MLR 0.9, θ_MLR −1; it walks 17.5 s there (none of the grid
walks 60 s below aid 0.30)."""


def baselines(env_id: str, seed: int = 0, action_dim: int | None = None) -> dict[str, Policy]:
    """The reference controllers of an id, by name (``<name>_baseline``; see the module docstring); ``action_dim``
    (the env's, when a kwarg changes it: ``Walk-v0``'s command modes) sizes them."""
    if env_id.startswith("nms_gym/Walk"):
        groups = (action_dim or 4) // 4
        return {
            "constant_baseline": constant_policy(np.tile(WALK_NEUTRAL_ACTION, groups)),
            "best_constant_baseline": constant_policy(np.tile(WALK_BEST_CONSTANT_ACTION, groups)),
            "random_baseline": random_policy(seed, 4 * groups),
        }
    if env_id.startswith("nms_gym/DBS"):
        return {
            "no_dbs_baseline": constant_policy(NO_DBS_ACTION),
            "dbs_130hz_baseline": constant_policy(DBS_130HZ_ACTION),
            "random_baseline": random_policy(seed, 2),
        }
    return {"constant_baseline": constant_policy(), "random_baseline": random_policy(seed)}


def evaluate_policy(
    policy: Policy,
    env_id: str = "nms_gym/HipSwing-v1",
    episodes: int = 8,
    seed: int = 10_000,
    env_kwargs: dict[str, Any] | None = None,
    warmup_s: float = METRICS_WARMUP_S,
) -> dict[str, Any]:
    """Run ``episodes`` episodes (seeds ``seed + i``) to their end — the time limit, or a task's own termination (a
    walker's fall; numerical failure is an error); returns ``{"episodes": [...], "mean": ..., "sd": ...}``, each
    episode with its ``return``, ``length_s`` and ``termination`` (``"time_limit"`` or the task's reason)."""
    if episodes < 1:
        raise ValueError(f"episodes: expected a positive integer, got {episodes}")
    import nms_gym  # noqa: F401  (registers the ids)

    venv = gym.make_vec(env_id, num_envs=episodes, vectorization_mode="vector_entry_point",
                        autoreset_mode="NextStep", **(env_kwargs or {}))  # fmt: skip
    steps = venv.max_episode_steps
    obs, info = venv.reset(seed=seed)
    ret = np.zeros(episodes)
    perr = np.zeros(episodes)
    aerr = np.zeros(episodes)
    effort = np.zeros(episodes)
    counted = 0
    tracking = "period_estimate_s" in info  # a hip-swing task: tracking errors and effort
    alive = np.ones(episodes, dtype=bool)  # episodes not yet ended (an ended one autoresets and is ignored)
    length = np.zeros(episodes)
    reason = ["time_limit"] * episodes
    last: dict[str, np.ndarray] = {}  # the clinical metrics of each episode's last info
    dt = venv.engine.cfg.control_dt
    for k in range(steps):  # NEXT_STEP: an episode's last info is the step that ends it
        action = np.asarray(policy(obs), dtype=np.float32)
        obs, reward, term, trunc, info = venv.step(action)
        ret += np.where(alive, reward, 0.0)
        length += np.where(alive, dt, 0.0)
        ended = alive & (term | trunc)
        if ended.any():
            for key in (c for c in info if c.startswith("clinical_")):
                last.setdefault(key, np.full(episodes, np.nan))[ended] = info[key][ended]
            for i in np.flatnonzero(ended & term):
                reason[i] = str(info["termination"][i])
        if any(reason[i] == "numerical_failure" for i in np.flatnonzero(ended)):
            raise RuntimeError(f"evaluation: numerical failure in episode(s) {np.flatnonzero(term).tolist()}")
        alive &= ~ended
        if not alive.any():
            break
        if tracking and (k + 1) * venv.engine.cfg.control_dt >= warmup_s:
            p_est, p_t = info["period_estimate_s"], info["target_period_s"]
            a_est, a_t = info["amplitude_estimate_rad"], info["target_amplitude_rad"]
            perr += np.where(p_est > 0, np.minimum(np.abs(p_est - p_t) / p_t, 1.0), 1.0)
            aerr += np.abs(a_est - a_t) / a_t
            counted += 1
        if tracking:
            effort += 0.5 * (info["excitation_flexor"] ** 2 + info["excitation_extensor"] ** 2)
    venv.close()
    per_episode = []
    for i in range(episodes):
        row = {"seed": seed + i, "return": float(ret[i]), "length_s": float(length[i]), "termination": reason[i]}
        if tracking:
            row["period_error"] = float(perr[i] / max(counted, 1))
            row["amplitude_error"] = float(aerr[i] / max(counted, 1))
            row["effort"] = float(effort[i] / steps)
        row.update({k: float(v[i]) for k, v in last.items()})
        per_episode.append(row)
    keys = [k for k in per_episode[0] if k not in ("seed", "termination")]
    mean = {k: float(np.nanmean([r[k] for r in per_episode])) for k in keys}
    sd = {k: float(np.nanstd([r[k] for r in per_episode])) for k in keys}
    return {"env_id": env_id, "episodes": per_episode, "mean": mean, "sd": sd}
