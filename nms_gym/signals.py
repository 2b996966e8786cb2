"""Generic analysis of sampled signals: level crossings, periods, phase lags and an oscillation test.

These functions know nothing of any model; they take a time vector ``t`` (s, strictly increasing) and one or two
signals sampled at those times, and are used both to validate the CPG and for gait metrics.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "cycles",
    "is_oscillating",
    "orbit_distance",
    "periods",
    "phase_lag",
    "phase_lags",
    "resample_cycle",
    "upcrossings",
]


def _as_series(t: ArrayLike, x: ArrayLike, name: str = "x") -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if t.ndim != 1 or x.shape != t.shape:
        raise ValueError(f"t and {name} must be 1-D arrays of the same length, got shapes {t.shape} and {x.shape}")
    return t, x


def upcrossings(t: ArrayLike, x: ArrayLike, level: float = 0.0) -> np.ndarray:
    """Times at which ``x`` crosses ``level`` upwards, linearly interpolated between samples.

    A crossing is counted between samples k and k+1 when ``x[k] < level <= x[k+1]``; pairs with a NaN are skipped.

    Args:
        t: sample times (s), 1-D.
        x: signal samples, same shape as ``t``.
        level: the crossing level.

    Returns:
        The crossing times (s), increasing; empty if there are none.
    """
    t, x = _as_series(t, x)
    below = x[:-1] < level
    above = x[1:] >= level
    k = np.flatnonzero(below & above)
    if k.size == 0:
        return np.empty(0)
    x0 = x[k]
    x1 = x[k + 1]
    frac = (level - x0) / (x1 - x0)
    return t[k] + frac * (t[k + 1] - t[k])


def periods(
    t: ArrayLike, x: ArrayLike, level: float = 0.0, discard: int = 0, t_from: float | None = None
) -> np.ndarray:
    """Successive periods of ``x``, as differences of its up-crossing times of ``level``.

    Args:
        t: sample times (s).
        x: signal samples.
        level: the crossing level.
        discard: number of leading periods to drop (transient), ≥ 0.
        t_from: if given, ignore up-crossings before this time (s).

    Returns:
        The periods (s), in order; empty if fewer than two up-crossings remain.
    """
    if discard < 0:
        raise ValueError(f"discard must be >= 0, got {discard!r}")
    up = upcrossings(t, x, level)
    if t_from is not None:
        up = up[up >= t_from]
    return np.diff(up)[discard:]


def phase_lags(
    t: ArrayLike, x_ref: ArrayLike, x_other: ArrayLike, level: float = 0.0, t_from: float | None = None
) -> np.ndarray:
    """Per-cycle lag of ``x_other`` behind ``x_ref``, in cycles in [0, 1).

    For each complete cycle of the reference (between two successive up-crossings r_k < r_{k+1}), the lag is
    (o − r_k)/(r_{k+1} − r_k) for the first up-crossing o of ``x_other`` in [r_k, r_{k+1}); cycles without one are
    skipped.

    Args:
        t: sample times (s).
        x_ref: reference signal.
        x_other: the other signal.
        level: the crossing level (for both signals).
        t_from: if given, only reference cycles starting at or after this time (s) are used.

    Returns:
        The lags, one per usable reference cycle.
    """
    t_arr, _ = _as_series(t, x_ref, "x_ref")
    _as_series(t_arr, x_other, "x_other")
    ref = upcrossings(t_arr, x_ref, level)
    oth = upcrossings(t_arr, x_other, level)
    if t_from is not None:
        ref = ref[ref >= t_from]
    if ref.size < 2 or oth.size == 0:
        return np.empty(0)
    start = ref[:-1]
    length = np.diff(ref)
    j = np.searchsorted(oth, start, side="left")
    valid = j < oth.size
    start, length, j = start[valid], length[valid], j[valid]
    o = oth[j]
    inside = o < start + length
    return (o[inside] - start[inside]) / length[inside]


def phase_lag(
    t: ArrayLike, x_ref: ArrayLike, x_other: ArrayLike, level: float = 0.0, t_from: float | None = None
) -> float:
    """Mean lag of ``x_other``'s up-crossings after ``x_ref``'s, in cycles in [0, 1).

    The per-cycle lags of :func:`phase_lags` are averaged on the circle (so that 0.99 and 0.01 average to 0).

    Returns:
        The circular mean lag in [0, 1), or NaN if no cycle is usable.
    """
    lags = phase_lags(t, x_ref, x_other, level, t_from)
    if lags.size == 0:
        return math.nan
    ang = 2.0 * np.pi * lags
    mean = math.atan2(float(np.mean(np.sin(ang))), float(np.mean(np.cos(ang)))) / (2.0 * math.pi)
    mean = mean % 1.0
    return 0.0 if mean >= 1.0 else mean


def is_oscillating(
    t: ArrayLike,
    x: ArrayLike,
    *,
    level: float | None = None,
    tail: float = 0.5,
    min_crossings: int = 3,
    min_ptp: float = 1e-3,
    max_decay: float = 0.5,
) -> bool:
    """Robust test for a sustained oscillation in the last part of a record.

    The last fraction ``tail`` of the record (by time) must have at least ``min_crossings`` up-crossings of ``level``
    and a peak-to-peak range above ``min_ptp``; and the oscillation must not be dying out: the peak-to-peak range of
    the second half of the tail must be at least ``(1 − max_decay)`` times that of its first half.

    Args:
        t: sample times (s).
        x: signal samples.
        level: crossing level; default: the midpoint of the tail's range (works for offset signals).
        tail: fraction of the record's duration that is examined, in (0, 1].
        min_crossings: minimum number of up-crossings in the tail.
        min_ptp: minimum peak-to-peak range in the tail (signal units).
        max_decay: largest accepted relative drop of the peak-to-peak range across the tail, in [0, 1).

    Returns:
        True if ``x`` oscillates in the tail, False otherwise (also for non-finite samples in the tail).
    """
    t, x = _as_series(t, x)
    if not 0.0 < tail <= 1.0:
        raise ValueError(f"tail must be in (0, 1], got {tail!r}")
    if not 0.0 <= max_decay < 1.0:
        raise ValueError(f"max_decay must be in [0, 1), got {max_decay!r}")
    if t.size < 4:
        return False
    t_start = t[-1] - tail * (t[-1] - t[0])
    sel = t >= t_start
    tt, xx = t[sel], x[sel]
    if tt.size < 4 or not np.all(np.isfinite(xx)):
        return False
    ptp = float(np.ptp(xx))
    if ptp <= min_ptp:
        return False
    lvl = 0.5 * (float(np.max(xx)) + float(np.min(xx))) if level is None else float(level)
    if upcrossings(tt, xx, lvl).size < min_crossings:
        return False
    mid = tt.size // 2
    first, second = float(np.ptp(xx[:mid])), float(np.ptp(xx[mid:]))
    return second >= (1.0 - max_decay) * first


def cycles(t: ArrayLike, x: ArrayLike, level: float = 0.0, t_from: float | None = None) -> list[tuple[float, float]]:
    """Complete cycles of ``x`` as (start, end) times between successive up-crossings of ``level``.

    Args:
        t: sample times (s).
        x: signal samples.
        level: the crossing level.
        t_from: if given, only cycles starting at or after this time (s).
    """
    up = upcrossings(t, x, level)
    if t_from is not None:
        up = up[up >= t_from]
    return [(float(a), float(b)) for a, b in itertools.pairwise(up)]


def resample_cycle(t: ArrayLike, signals: ArrayLike, start: float, end: float, n: int = 200) -> np.ndarray:
    """Signals (K, m) linearly interpolated at ``n`` equally spaced phases of the cycle [start, end).

    Returns an (n, m) array; row j is at time start + j (end - start) / n.
    """
    t = np.asarray(t, dtype=np.float64)
    s = np.asarray(signals, dtype=np.float64)
    if s.ndim == 1:
        s = s[:, None]
    if s.shape[0] != t.shape[0]:
        raise ValueError(f"signals must have one row per sample of t, got {s.shape} and {t.shape}")
    tq = start + (end - start) * np.arange(n) / n
    return np.stack([np.interp(tq, t, s[:, j]) for j in range(s.shape[1])], axis=1)


def orbit_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Largest pointwise Euclidean distance between two phase-resampled cycles (same shape (n, m))."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"cycles must have the same shape, got {a.shape} and {b.shape}")
    return float(np.sqrt(((a - b) ** 2).sum(axis=1)).max())
