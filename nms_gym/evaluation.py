"""Evaluation of upper controllers (agents or baselines) on the envs, with the task and clinical metrics.

A *policy* is any callable mapping a batch of observations (n, n_obs) to a batch of normalised actions (n, A).
``evaluate_policy`` runs ``episodes`` episodes in parallel in the native batched env, each with its own seed
``seed + i``, and reports per-episode and aggregate numbers:

* ``return``: the sum of the task reward over the episode;
* hip-swing tasks: ``period_error`` / ``amplitude_error``, the mean relative tracking errors |P_est − P*|/P* and
  |A_est − A*|/A* over the steps after ``warmup_s`` (steps where no period has been measured yet count as error 1,
  as in the reward), and ``effort``, the mean over steps of the mean squared excitation of the two driven muscles;
* ``clinical_*``: the episode's metrics from the env's final info (:mod:`nms_gym.metrics`; for ``DBS-v1`` also the
  beta RMS, stimulation energy, amplitude and frequency).

Baselines (:func:`baselines`): on the hip-swing ids :func:`constant_policy` (the seed paper's fixed MLR command:
i_inj 0, σs 10, α_MLR 1, θ_MLR 0) and :func:`random_policy` (uniform random actions, seeded); on ``DBS-v1`` no
stimulation, continuous 130 Hz stimulation at amplitude 0.5 (clinical open-loop DBS), the best constant of a grid
(:func:`evaluate_constants`), single- and dual-threshold adaptive DBS on the electrode's beta
(:func:`single_threshold_policy`, :func:`dual_threshold_policy`), a PID on it (:func:`pid_policy`) and random
settings.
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


def dbs_action(amplitude: float | np.ndarray, frequency_hz: float | np.ndarray) -> np.ndarray:
    """The DBS envs' normalised action (..., 2) float32 for stimulator settings (amplitude in [0, 1], frequency in Hz;
    scalars give (2,), arrays broadcast), by the controller's action ranges (``nms_gym/upper/bg.toml``)."""
    from .upper.bg import BGControllerParams

    p = BGControllerParams.default()
    phys = np.stack(np.broadcast_arrays(np.asarray(amplitude, np.float64), np.asarray(frequency_hz, np.float64)), -1)
    lo = np.array([p.dbs_amplitude_range[0], p.dbs_frequency_range[0]])
    hi = np.array([p.dbs_amplitude_range[1], p.dbs_frequency_range[1]])
    if not np.all((phys >= lo) & (phys <= hi)):
        raise ValueError(f"dbs_action: amplitude and frequency must lie in {lo.tolist()} .. {hi.tolist()}, got "
                         f"{phys.tolist()}")  # fmt: skip
    return (2.0 * (phys - lo) / (hi - lo) - 1.0).astype(np.float32)


DBS_130HZ_ACTION = dbs_action(0.5, 130.0)
"""The DBS envs' action for continuous 130 Hz stimulation at amplitude 0.5 (clinical open-loop DBS; docs/bg)."""
NO_DBS_ACTION = dbs_action(0.0, 130.0)
"""The DBS envs' action for no stimulation (amplitude 0)."""
DBS_BEST_CONSTANT_ACTION = dbs_action(0.25, 160.0)
"""``DBS-v1``'s best constant stimulation of a 5 × 14 grid (amplitudes 0.1–1, 0.5–200 Hz; 4 episodes each,
``tests/test_dbs.py``): amplitude 0.25 at 160 Hz."""


def _lfp_beta(obs: np.ndarray) -> np.ndarray:
    """The electrode's beta RMS (spikes/s) from a batch of DBS observations."""
    from .tasks.dbs import OBSERVATIONS

    k = next(i for i, o in enumerate(OBSERVATIONS) if o.name == "lfp_beta_rms")
    return np.asarray(obs, dtype=np.float64)[:, k] * OBSERVATIONS[k].scale


def _beta_ref() -> float:
    from .tasks.dbs import DBSParams

    return DBSParams.default().beta_ref_rms


def single_threshold_policy(threshold: float = 0.4, amplitude: float = 0.5, frequency_hz: float = 130.0,
                            ramp_s: float = 0.25, control_dt: float = 0.02) -> Policy:  # fmt: skip
    """Single-threshold adaptive DBS after Little et al. 2013 (Ann Neurol 74:449): stimulate at ``amplitude`` while
    the electrode's beta RMS exceeds ``threshold`` × the task's unstimulated ``beta_ref_rms``, off below it; the
    amplitude ramps on and off over ``ramp_s`` (Little et al. ramped over 250 ms to avoid paraesthesias)."""
    thr = threshold * _beta_ref()
    rate = amplitude * control_dt / ramp_s
    state: dict[str, np.ndarray] = {}

    def policy(obs: np.ndarray) -> np.ndarray:
        beta = _lfp_beta(obs)
        a = state.setdefault("amp", np.zeros(beta.shape[0]))
        target = np.where(beta > thr, amplitude, 0.0)
        a += np.clip(target - a, -rate, rate)
        return dbs_action(a, frequency_hz)

    return policy


def dual_threshold_policy(lower: float = 0.2, upper: float = 0.4, step: float = 0.05, max_amplitude: float = 0.75,
                          frequency_hz: float = 130.0) -> Policy:  # fmt: skip
    """Dual-threshold adaptive DBS after Velisar et al. 2019 (Brain Stimul 12:868): the amplitude rises by ``step``
    per control step while the electrode's beta RMS is above ``upper`` × ``beta_ref_rms``, falls by ``step`` while it
    is below ``lower`` × ``beta_ref_rms``, and holds between, within [0, ``max_amplitude``]."""
    ref = _beta_ref()
    state: dict[str, np.ndarray] = {}

    def policy(obs: np.ndarray) -> np.ndarray:
        beta = _lfp_beta(obs)
        a = state.setdefault("amp", np.zeros(beta.shape[0]))
        a += np.where(beta > upper * ref, step, np.where(beta < lower * ref, -step, 0.0))
        np.clip(a, 0.0, max_amplitude, out=a)
        return dbs_action(a, frequency_hz)

    return policy


def pid_policy(target: float = 0.2, kp: float = 0.5, ki: float = 2.0, kd: float = 0.0, max_amplitude: float = 0.75,
               frequency_hz: float = 130.0, control_dt: float = 0.02) -> Policy:  # fmt: skip
    """A PID controller of the amplitude on the electrode's beta RMS: error e = beta / ``beta_ref_rms`` − ``target``,
    amplitude = clip(kp e + ki ∫e dt + kd de/dt, 0, ``max_amplitude``) at ``frequency_hz``; the integral is held
    within [0, max_amplitude / ki] (anti-windup)."""
    ref = _beta_ref()
    state: dict[str, np.ndarray] = {}

    def policy(obs: np.ndarray) -> np.ndarray:
        e = _lfp_beta(obs) / ref - target
        integ = state.setdefault("i", np.zeros(e.shape[0]))
        prev = state.setdefault("e", e.copy())
        integ += e * control_dt
        np.clip(integ, 0.0, max_amplitude / ki if ki > 0 else 0.0, out=integ)
        a = np.clip(kp * e + ki * integ + kd * (e - prev) / control_dt, 0.0, max_amplitude)
        prev[:] = e
        return dbs_action(a, frequency_hz)

    return policy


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
            "best_constant_baseline": constant_policy(DBS_BEST_CONSTANT_ACTION),
            "single_threshold_baseline": single_threshold_policy(),
            "dual_threshold_baseline": dual_threshold_policy(),
            "pid_baseline": pid_policy(),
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
    seeds: list[int] | None = None,
) -> dict[str, Any]:
    """Run ``episodes`` episodes (seeds ``seed + i``, or the given ``seeds``, one per episode) to their end — the time
    limit, or a task's own termination (a walker's fall; numerical failure is an error); returns ``{"episodes": [...],
    "mean": ..., "sd": ...}``, each episode with its ``return``, ``length_s`` and ``termination`` (``"time_limit"`` or
    the task's reason)."""
    if episodes < 1:
        raise ValueError(f"episodes: expected a positive integer, got {episodes}")
    seeds = [seed + i for i in range(episodes)] if seeds is None else [int(v) for v in seeds]
    if len(seeds) != episodes:
        raise ValueError(f"seeds: expected one per episode ({episodes}), got {len(seeds)}")
    import nms_gym  # noqa: F401  (registers the ids)

    venv = gym.make_vec(env_id, num_envs=episodes, vectorization_mode="vector_entry_point",
                        autoreset_mode="NextStep", **(env_kwargs or {}))  # fmt: skip
    steps = venv.max_episode_steps
    obs, info = venv.reset(seed=seeds)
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
        row = {"seed": seeds[i], "return": float(ret[i]), "length_s": float(length[i]), "termination": reason[i]}
        if tracking:
            row["period_error"] = float(perr[i] / max(counted, 1))
            row["amplitude_error"] = float(aerr[i] / max(counted, 1))
            row["effort"] = float(effort[i] / steps)
        row.update({k: float(v[i]) for k, v in last.items()})
        per_episode.append(row)
    mean, sd = _stats(per_episode)
    return {"env_id": env_id, "episodes": per_episode, "mean": mean, "sd": sd}


def _stats(episodes: list[dict[str, Any]]) -> tuple[dict[str, float], dict[str, float]]:
    """Mean and sd over episodes of every numeric entry, ignoring NaN (an entry NaN in every episode, such as the
    pulse frequency of no stimulation, stays NaN)."""
    keys = [k for k in episodes[0] if k not in ("seed", "termination")]
    mean, sd = {}, {}
    for k in keys:
        v = np.array([e[k] for e in episodes], dtype=np.float64)
        v = v[np.isfinite(v)]
        mean[k] = float(v.mean()) if v.size else float("nan")
        sd[k] = float(v.std()) if v.size else float("nan")
    return mean, sd


def evaluate_constants(
    actions: np.ndarray,
    env_id: str,
    episodes: int = 4,
    seed: int = 10_000,
    env_kwargs: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Evaluate K constant normalised actions (K, A) at once, each over ``episodes`` episodes (the same seeds
    ``seed + i`` for every action, so the comparison is paired), in one native batched env of K · episodes envs.

    Returns one ``{"action", "mean", "sd", "episodes"}`` per action, as :func:`evaluate_policy` reports them."""
    acts = np.asarray(actions, dtype=np.float32)
    if acts.ndim != 2 or acts.shape[0] < 1:
        raise ValueError(f"actions: expected an array (K, A) of K >= 1 normalised actions, got shape {acts.shape}")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes: expected a positive integer, got {episodes!r}")
    rows = np.repeat(acts, episodes, axis=0)  # action k's episodes are rows k·episodes … (k + 1)·episodes − 1

    def policy(obs: np.ndarray) -> np.ndarray:
        return rows

    result = evaluate_policy(policy, env_id, rows.shape[0], seed, env_kwargs,
                             seeds=[seed + i % episodes for i in range(rows.shape[0])])["episodes"]  # fmt: skip
    out = []
    for k in range(acts.shape[0]):
        eps = result[k * episodes : (k + 1) * episodes]
        mean, sd = _stats(eps)
        out.append({"action": acts[k].tolist(), "episodes": eps, "mean": mean, "sd": sd})
    return out
