"""The online swing estimates shared by the tasks that score a rhythmic joint (compiled, one row at a time), and
the Python side around them: the estimator's arrays in a task's kernel state, their reset, and the episode trace of
the joint angle with the clinical metrics over it.

``A_est`` = peak-to-peak angle (rad) over the last measured period (the fallback period until one is measured), at
most ``history`` control steps; ``P_est`` = time between the last two upward crossings of the angle through its
running mean (exponential moving average, update factor ``alpha`` per control step); NaN until two crossings.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

from .._config import ConfigError
from .._limits import check_recording
from ..loop import LoopConfig
from ..metrics import METRIC_NAMES, clinical_metrics

PREALLOCATED_STEPS = 10_000
"""Control steps of an episode trace allocated up front at most (200 s at 20 ms); a longer episode grows it."""


@nb.njit(cache=True, error_model="numpy")
def update_swing(i, angle, t, dt, alpha, hist, pos, filled, mean, prev, last_cross, period_est, amp_est, fallback):
    """Update row ``i``'s estimates with the angle (rad) at the end of the control step ending at time ``t`` (s).

    ``hist`` (n, history) is the angle ring buffer, ``pos``/``filled`` its write position and valid entries, ``mean``
    the running mean, ``prev`` the previous angle, ``last_cross`` the time of the last upward mean crossing (NaN before
    the first), ``period_est``/``amp_est`` the estimates; ``fallback`` the period (s) spanned while ``P_est`` is
    unknown.
    """
    nh = hist.shape[1]
    hist[i, pos[i]] = angle
    pos[i] = (pos[i] + 1) % nh
    filled[i] = min(filled[i] + 1, nh)
    span = period_est[i] if np.isfinite(period_est[i]) else fallback  # one cycle: measured, else the fallback
    length = min(max(int(np.rint(span / dt)), 1), nh, filled[i])
    hi = -np.inf
    lo = np.inf
    for j in range(length):
        v = hist[i, (pos[i] - 1 - j) % nh]
        hi = max(hi, v)
        lo = min(lo, v)
    amp_est[i] = hi - lo
    mean[i] += alpha * (angle - mean[i])
    if prev[i] < mean[i] and angle >= mean[i]:
        d = angle - prev[i]
        frac = (mean[i] - prev[i]) / d if d != 0.0 else 0.0
        tc = t - dt + frac * dt
        if np.isfinite(last_cross[i]):
            period_est[i] = tc - last_cross[i]
        last_cross[i] = tc
    prev[i] = angle


def held_trunk_network(network: str) -> LoopConfig:
    """The packaged network of a hip-swing task; a free body (a walking network) is refused: these tasks score a
    held-trunk swing and have no fall check."""
    cfg = LoopConfig.packaged(network)
    if cfg.fixed_trunk is None:
        raise ConfigError(f"network: {network!r} is a free body (a walking network): this task scores a "
                          "held-trunk hip swing and has no fall check; walk with nms_gym/Walk-v0")
    return cfg


def swing_arrays(n: int, control_dt: float, mean_tau: float, history_s: float, episode_steps: int | None,
                 trace_chunk: int) -> dict[str, Any]:  # fmt: skip
    """The estimator's fields of a task's kernel state for ``n`` rows (``dt``, ``alpha``, ``hist`` of ``history_s``,
    ``pos``, ``filled``, ``mean``, ``prev``, ``last_cross``, ``period_est``, ``amp_est``: :func:`update_swing`) and the
    episode ``trace``, sized to ``episode_steps`` (else ``trace_chunk``) control steps; :func:`reset_swing` starts
    them."""
    history = math.ceil(history_s / control_dt) + 2
    if episode_steps:
        check_trace(n, episode_steps, 8)
    capacity = (min(episode_steps, PREALLOCATED_STEPS) if episode_steps else trace_chunk) + 1
    return {
        "dt": float(control_dt),
        "alpha": control_dt / max(mean_tau, control_dt),
        "hist": np.zeros((n, history)),
        "pos": np.zeros(n, dtype=np.int64),
        "filled": np.zeros(n, dtype=np.int64),
        "mean": np.zeros(n),
        "prev": np.zeros(n),
        "last_cross": np.full(n, np.nan),
        "period_est": np.full(n, np.nan),
        "amp_est": np.zeros(n),
        "trace": np.zeros((n, capacity)),
    }


def reset_swing(ks: Any, rows: np.ndarray, angle: np.ndarray) -> None:
    """Start the estimates and the trace of ``rows`` of the kernel state ``ks`` at the joint ``angle`` (rad, one per
    row): the history filled with it, no crossing, no period, zero amplitude."""
    ks.hist[rows] = angle[:, None]
    ks.pos[rows] = 0
    ks.filled[rows] = 0
    ks.mean[rows] = angle
    ks.prev[rows] = angle
    ks.last_cross[rows] = np.nan
    ks.period_est[rows] = np.nan
    ks.amp_est[rows] = 0.0
    ks.trace[rows, 0] = angle


def check_trace(n: int, steps: int, bytes_per_step: int) -> None:
    """Refuse an episode trace of ``steps`` steps for ``n`` rows above the recording limit
    (:func:`nms_gym._limits.check_recording`), naming ``episode_steps``."""
    check_recording("the episode trace", f"episode_steps = {steps:,} for {n} env(s)", n * (steps + 1),
                    bytes_per_step, "shorten the episodes (episode_steps, max_episode_steps) or use fewer envs")


def grown_capacity(cap: int, max_steps: int, trace_chunk: int) -> int:
    """The next capacity of a trace that must hold step ``max_steps``: doubled (at least ``trace_chunk`` more), so
    that an episode of N steps copies its trace O(log N) times, not O(N / chunk)."""
    new = cap
    while new < max_steps:
        new += max(trace_chunk, new)
    return new


def grown_trace(ks: Any, max_steps: int, trace_chunk: int) -> Any:
    """``ks`` itself if its trace holds step ``max_steps``, else a copy whose trace is long enough
    (:func:`grown_capacity`; the recorded part kept). A growth beyond the recording limit is refused."""
    cap = ks.trace.shape[1] - 1
    if max_steps <= cap:
        return ks
    new = grown_capacity(cap, max_steps, trace_chunk)
    check_trace(ks.trace.shape[0], new, 8)
    grown = np.zeros((ks.trace.shape[0], new + 1))
    grown[:, : cap + 1] = ks.trace
    return ks._replace(trace=grown)


def trace_metrics(trace_row: np.ndarray, steps: int, control_dt: float, warmup_s: float) -> dict[str, float]:
    """Clinical metrics (:func:`nms_gym.metrics.clinical_metrics`) of the first ``steps`` control steps of a row's
    trace, after ``warmup_s`` (at most half the episode)."""
    angle = trace_row[: steps + 1]
    bad = np.flatnonzero(~np.isfinite(angle))
    if bad.size:  # a numerical failure: the episode up to its last finite sample
        angle = angle[: int(bad[0])]
    if angle.shape[0] < 2:
        return dict.fromkeys(METRIC_NAMES, math.nan)
    t = np.arange(angle.shape[0]) * control_dt
    return clinical_metrics(t, angle, t_from=min(warmup_s, 0.5 * t[-1]))
