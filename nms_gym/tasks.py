"""Tasks: what the upper controller (the agent) is asked to do, and how it is scored.

:class:`SwingTrackingTask` — track a target swing period and amplitude of the driven hip that are drawn per
episode and may change once mid-episode (the paper's speed change). All arithmetic of the reward lives here,
vectorised over a leading batch axis of environments; the env only calls it.

Online estimates (updated every control step from the hip angle):

* amplitude estimate ``A_est`` = peak-to-peak hip angle (rad) over the last measured period (the target period
  until a period has been measured), at most ``history`` control steps;
* period estimate ``P_est`` = time between the last two upward crossings of the hip angle through its running
  mean (exponential moving average with time constant ``mean_tau`` s); NaN until two crossings were seen.

Reward per step (weights from the task file; each term is also reported in ``info``; the reward is their sum,
in this order)::

    reward_period    = -w_period    * min(|P_est - P*| / P*, 1)      (1 while P_est is unknown)
    reward_amplitude = -w_amplitude * min(|A_est - A*| / A*, 1)
    reward_effort    = -w_effort    * mean over the driven muscles of u^2   (normalised excitation, end of step)
    reward_smooth    = -w_smooth    * mean((a_t - a_{t-1})^2) / 4    (normalised actions in [-1, 1])
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numba as nb
import numpy as np

from ._config import ConfigError, from_mapping, override, read_toml

REWARD_TERMS = ("reward_period", "reward_amplitude", "reward_effort", "reward_smooth")


@dataclass(frozen=True)
class TaskParams:
    """Swing-tracking task parameters (packaged defaults in ``nms_gym/envs/hip_swing_task.toml``)."""

    period_range: tuple[float, float]  # s, target swing period P* drawn uniformly
    amplitude_range: tuple[float, float]  # rad, target peak-to-peak hip angle A* drawn uniformly
    change_probability: float  # probability that the targets change once during the episode
    change_time_range: tuple[float, float]  # s, time of that change (uniform)
    w_period: float
    w_amplitude: float
    w_effort: float
    w_smooth: float
    mean_tau: float = 2.0  # s, time constant of the running mean used for the period estimate

    def __post_init__(self) -> None:
        for name in ("period_range", "amplitude_range", "change_time_range"):
            lo, hi = getattr(self, name)
            if not (0.0 <= lo <= hi):
                raise ConfigError(f"TaskParams.{name}: expected [low, high] with 0 <= low <= high, got {[lo, hi]}")
        if self.period_range[0] <= 0 or self.amplitude_range[0] <= 0:
            raise ConfigError("TaskParams: period_range and amplitude_range must be positive")
        if not 0.0 <= self.change_probability <= 1.0:
            raise ConfigError(f"TaskParams.change_probability: expected a probability, got {self.change_probability}")
        for name in ("w_period", "w_amplitude", "w_effort", "w_smooth", "mean_tau"):
            if getattr(self, name) < 0:
                raise ConfigError(f"TaskParams.{name}: must be >= 0, got {getattr(self, name)}")

    @classmethod
    def from_toml(cls, path: str | Path) -> TaskParams:
        """Load a task file strictly."""
        return from_mapping(cls, read_toml(path), where=Path(path).name)

    @classmethod
    def default(cls) -> TaskParams:
        """The packaged default task."""
        return _default_task()

    def updated(self, changes: dict) -> TaskParams:
        """A validated copy with some fields changed (unknown fields are errors naming them)."""
        return override(self, changes, where="task")


@functools.cache
def _default_task() -> TaskParams:
    with resources.as_file(resources.files("nms_gym.envs") / "hip_swing_task.toml") as p:
        return TaskParams.from_toml(p)


class SwingTrackingTask:
    """Vectorised swing-tracking task state for ``n`` environments.

    Args:
        params: task parameters.
        n: number of environments.
        control_dt: control period (s).
        history: number of control steps of hip angle kept for the amplitude estimate (bounds the window).
    """

    def __init__(self, params: TaskParams, n: int, control_dt: float, history: int):
        self.params = params
        self.n = n
        self.dt = control_dt
        self.W = history
        self.hist = np.zeros((n, history))
        self.pos = np.zeros(n, dtype=np.int64)
        self.filled = np.zeros(n, dtype=np.int64)
        self.mean = np.zeros(n)
        self.prev = np.zeros(n)
        self.last_cross = np.full(n, np.nan)
        self.period_est = np.full(n, np.nan)
        self.amp_est = np.zeros(n)
        self.target = np.zeros((n, 2))  # current P*, A*
        self.target_next = np.zeros((n, 2))  # after the change
        self.change_time = np.full(n, np.inf)
        self._w = self.weights()
        self._alpha = self.dt / max(params.mean_tau, self.dt)  # running-mean update factor per control step
        # what task_step reads besides (t, hip) and the step's inputs; the arrays are updated in place, never rebound
        self.kernel_state = (
            self.dt, self._alpha, self.hist, self.pos, self.filled, self.mean, self.prev, self.last_cross,
            self.period_est, self.amp_est, self.target, self.target_next, self.change_time, self._w,
        )  # fmt: skip

    def reset_rows(self, rows: np.ndarray, rngs: list[np.random.Generator], hip: np.ndarray) -> None:
        """Draw new targets for ``rows`` (one generator per row, in order) and clear their estimates."""
        p = self.params
        for i, rng in zip(rows, rngs, strict=True):
            first = (rng.uniform(*p.period_range), rng.uniform(*p.amplitude_range))
            changes = rng.uniform() < p.change_probability
            t_change = rng.uniform(*p.change_time_range)
            second = (rng.uniform(*p.period_range), rng.uniform(*p.amplitude_range))
            self.target[i] = first
            self.target_next[i] = second if changes else first
            self.change_time[i] = t_change if changes else np.inf
        self.hist[rows] = hip[rows, None]
        self.pos[rows] = 0
        self.filled[rows] = 0
        self.mean[rows] = hip[rows]
        self.prev[rows] = hip[rows]
        self.last_cross[rows] = np.nan
        self.period_est[rows] = np.nan
        self.amp_est[rows] = 0.0

    def update(self, t: np.ndarray, hip: np.ndarray) -> None:
        """Advance the estimates with the hip angle ``hip`` (rad) sampled at episode time ``t`` (s)."""
        _update_estimates(
            t, hip, self.dt, self._alpha, self.hist, self.pos, self.filled, self.mean, self.prev, self.last_cross,
            self.period_est, self.amp_est, self.target, self.target_next, self.change_time,
        )  # fmt: skip

    def weights(self) -> np.ndarray:
        """The reward weights in ``REWARD_TERMS`` order."""
        p = self.params
        return np.array([p.w_period, p.w_amplitude, p.w_effort, p.w_smooth])

    def reward_into(
        self, U: np.ndarray, driven: np.ndarray, action: np.ndarray, prev_action: np.ndarray, out: np.ndarray
    ) -> None:
        """Write the reward terms of every row into ``out[:, :4]`` and the reward (their sum) into ``out[:, 4]``.

        ``U[:, driven]`` (float64, (n, 16) and int64 indices) are the driven muscles' excitations; ``action`` and
        ``prev_action`` (n, 4) float64 the normalised actions (the definitions are in the module docstring)."""
        _reward_terms(self.period_est, self.amp_est, self.target, U, driven, action, prev_action, self._w, out)

    @staticmethod
    def total(terms: dict[str, np.ndarray]) -> np.ndarray:
        """The reward: the plain sum of the terms in ``REWARD_TERMS`` order."""
        total = terms[REWARD_TERMS[0]].copy()
        for k in REWARD_TERMS[1:]:
            total = total + terms[k]
        return total


@nb.njit(cache=True, error_model="numpy")
def _reward_terms(period_est, amp_est, target, U, driven, action, prev_action, w, out):
    """out[:, 0:4] = the reward terms of every row (module docstring), out[:, 4] = their sum in that order.

    ``U[:, driven]`` are the driven muscles' excitations."""
    n = out.shape[0]
    nd = driven.shape[0]
    na = action.shape[1]
    for i in range(n):
        pt = target[i, 0]
        at = target[i, 1]
        perr = abs(period_est[i] - pt) / pt if np.isfinite(period_est[i]) else 1.0
        aerr = abs(amp_est[i] - at) / at
        eff = 0.0
        for j in range(nd):
            eff += U[i, driven[j]] ** 2
        sm = 0.0
        for j in range(na):
            sm += (action[i, j] - prev_action[i, j]) ** 2
        out[i, 0] = -w[0] * min(perr, 1.0)
        out[i, 1] = -w[1] * min(aerr, 1.0)
        out[i, 2] = -w[2] * (eff / nd)
        out[i, 3] = -w[3] * (sm / na) / 4.0
        out[i, 4] = ((out[i, 0] + out[i, 1]) + out[i, 2]) + out[i, 3]


@nb.njit(cache=True, error_model="numpy")
def _update_estimates(
    t, hip, dt, alpha, hist, pos, filled, mean, prev, last_cross, period_est, amp_est, target, target_next, change_time
):
    """In-place estimator update for every row (see the module docstring for the definitions)."""
    n, w = hist.shape
    for i in range(n):
        if t[i] >= change_time[i]:
            target[i, 0] = target_next[i, 0]
            target[i, 1] = target_next[i, 1]
            change_time[i] = np.inf
        hist[i, pos[i]] = hip[i]
        pos[i] = (pos[i] + 1) % w
        filled[i] = min(filled[i] + 1, w)
        span = period_est[i] if np.isfinite(period_est[i]) else target[i, 0]  # one cycle: measured, else target
        length = min(max(int(np.rint(span / dt)), 1), w, filled[i])
        hi = -np.inf
        lo = np.inf
        for j in range(length):
            v = hist[i, (pos[i] - 1 - j) % w]
            hi = max(hi, v)
            lo = min(lo, v)
        amp_est[i] = hi - lo
        mean[i] += alpha * (hip[i] - mean[i])
        if prev[i] < mean[i] and hip[i] >= mean[i]:
            d = hip[i] - prev[i]
            frac = (mean[i] - prev[i]) / d if d != 0.0 else 0.0
            tc = t[i] - dt + frac * dt
            if np.isfinite(last_cross[i]):
                period_est[i] = tc - last_cross[i]
            last_cross[i] = tc
        prev[i] = hip[i]


@nb.njit(cache=True, error_model="numpy")
def task_step(t, hip, U, driven, action, prev_action, out, dt, alpha, hist, pos, filled, mean, prev, last_cross,
              period_est, amp_est, target, target_next, change_time, w):  # fmt: skip
    """:meth:`SwingTrackingTask.update` then :meth:`SwingTrackingTask.reward_into`, in one compiled call (the engine's
    per-step path): the estimates advanced with ``hip`` at times ``t``, then the reward terms into ``out``; the
    arguments after ``out`` are the task's :attr:`SwingTrackingTask.kernel_state`."""
    _update_estimates(t, hip, dt, alpha, hist, pos, filled, mean, prev, last_cross, period_est, amp_est, target,
                      target_next, change_time)  # fmt: skip
    _reward_terms(period_est, amp_est, target, U, driven, action, prev_action, w, out)
