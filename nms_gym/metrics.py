"""Clinical gait metrics computed from a recorded hip-angle trace (the env calls them at episode end).

Conventions follow docs/notes/pd_and_validation.md §2:

* **Cycles** are delimited by hip-flexion peaks (maxima of the hip angle). Peaks are searched on the angle
  low-passed at ``lowpass_hz`` (default 3 Hz, zero-phase 4th-order Butterworth, below the 3–8 Hz tremor/freeze
  band: a tremor riding on the swing would otherwise move the peaks by tens of ms), and ROM is measured on that
  same smoothed angle (the movement's excursion, not the tremor's). A peak must stand out by a minimum
  prominence, ``max(min_prominence_rad, min_prominence_frac × (95th − 5th percentile of the angle))`` (default
  0.02 rad and 25 % of the robust range: a 4–6 Hz tremor or a small trembling ripple on the swing is not a cycle),
  and peaks are at least ``min_spacing_s`` apart (default 0.3 s, i.e. at most 200 swing cycles/min; the
  fastest CPG rhythm the σs range gives is ≈ 2.5 Hz at σs = 50, docs/notes/cpg_model.md §4.1). Peak times and
  values are refined by a parabola through the three samples around each peak, so that 50 Hz sampling (the control
  rate) resolves cycle times to well under 1 ms instead of the ±10 ms of the sample grid.
* **Cycle time** = time between successive flexion peaks (one hip's swing cycle = one stride); **cadence** here is
  swing cycles (strides) per minute (clinical cadence in steps/min is twice that for symmetric gait).
* **Per-cycle ROM** = mean of the two bounding flexion peaks − the (refined) minimum between them.
* **Spectral metrics** use the hip angular velocity (given, or ``np.gradient`` of the angle), a Welch PSD with
  4 s Hann windows (0.25 Hz resolution), 50 % overlap and mean removal; band power is the PSD summed over
  ``lo <= f < hi``. ``freeze_index`` = power 3–8 Hz / power 0.5–3 Hz (Moore, MacDougall & Ondo 2008; thresholds
  2.3 Moore, 1.5 Bachlin, 1.47 Zach), ``tremor_band_power`` = power 4–6 Hz / power 0.5–12 Hz (PD rest tremor 4–6 Hz).
  A metric whose band reaches above the Nyquist frequency is NaN (50 Hz sampling covers both), and so are both for
  a motionless record (velocity range below ``MOTIONLESS_RAD_S``).

Undefined values are NaN, never exceptions: cycle metrics with fewer than 2 complete cycles, spectral metrics of a
motionless or too short record. Malformed input (shapes, non-finite samples, non-increasing time) raises
``ValueError`` naming the argument.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import signal as sps

__all__ = [
    "FREEZE_BAND_HZ",
    "LOCOMOTOR_BAND_HZ",
    "METRIC_NAMES",
    "TREMOR_BAND_HZ",
    "TREMOR_REFERENCE_BAND_HZ",
    "Cycles",
    "band_power",
    "clinical_metrics",
    "detect_cycles",
    "freeze_index",
    "freeze_index_windows",
]

METRIC_NAMES: tuple[str, ...] = (
    "swing_period_s",
    "cadence_per_min",
    "hip_rom_rad",
    "cycle_time_cv",
    "tremor_band_power",
    "freeze_index",
    "n_cycles",
)
"""Keys of :func:`clinical_metrics`, in order."""

FREEZE_BAND_HZ = (3.0, 8.0)
LOCOMOTOR_BAND_HZ = (0.5, 3.0)
TREMOR_BAND_HZ = (4.0, 6.0)
TREMOR_REFERENCE_BAND_HZ = (0.5, 12.0)
WELCH_WINDOW_S = 4.0
MIN_CYCLES = 2
MOTIONLESS_RAD_S = 1e-9
"""A velocity whose peak-to-peak range is below this (rad/s) is motionless: its spectral ratios are NaN."""


# ----------------------------------------------------------------------------------------------------------------------
# input checks
# ----------------------------------------------------------------------------------------------------------------------


def _series(name: str, x: ArrayLike, n: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a 1-D array of numbers ({exc})") from None
    if arr.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array, got shape {arr.shape}")
    if n is not None and arr.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},) like t, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValueError(f"{name}: non-finite sample at index {bad} ({arr[bad]!r})")
    return arr


def _time(t: ArrayLike) -> np.ndarray:
    tt = _series("t", t)
    if tt.size >= 2 and not np.all(np.diff(tt) > 0.0):
        bad = int(np.flatnonzero(np.diff(tt) <= 0.0)[0])
        raise ValueError(f"t: must be strictly increasing (t[{bad + 1}] = {tt[bad + 1]!r} <= t[{bad}] = {tt[bad]!r})")
    return tt


# ----------------------------------------------------------------------------------------------------------------------
# cycles
# ----------------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Cycles:
    """Flexion peaks and the cycles between them.

    Attributes:
        peak_times: refined times of the flexion peaks (s), increasing.
        peak_values: refined hip angle at the peaks (rad).
        trough_values: refined minimum between successive peaks (rad), one per cycle.
        cycle_times: differences of successive peak times (s), one per cycle.
        roms: per-cycle range of motion, mean of the bounding peaks − trough (rad).
    """

    peak_times: np.ndarray
    peak_values: np.ndarray
    trough_values: np.ndarray
    cycle_times: np.ndarray
    roms: np.ndarray

    @property
    def n_cycles(self) -> int:
        """Number of complete cycles (peaks − 1, or 0)."""
        return int(self.cycle_times.size)


def _refine(t: np.ndarray, x: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Parabolic refinement of the extrema at indices ``k`` (interior samples): (times, values)."""
    k = np.asarray(k, dtype=np.int64)
    inner = (k > 0) & (k < x.size - 1)
    tk = t[k].copy()
    xk = x[k].copy()
    if np.any(inner):
        ki = k[inner]
        y0, y1, y2 = x[ki - 1], x[ki], x[ki + 1]
        den = y0 - 2.0 * y1 + y2
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(den != 0.0, 0.5 * (y0 - y2) / den, 0.0)
        d = np.clip(d, -0.5, 0.5)
        h = np.where(d >= 0.0, t[ki + 1] - t[ki], t[ki] - t[ki - 1])
        tk[inner] = t[ki] + d * h
        xk[inner] = y1 - 0.25 * (y0 - y2) * d
    return tk, xk


def detect_cycles(
    t: ArrayLike,
    hip_angle: ArrayLike,
    *,
    min_prominence_rad: float = 0.02,
    min_prominence_frac: float = 0.25,
    min_spacing_s: float = 0.3,
    lowpass_hz: float | None = 3.0,
) -> Cycles:
    """Detect hip-flexion peaks and the cycles between them (see the module docstring for the rules).

    Args:
        t: sample times (s), 1-D, strictly increasing.
        hip_angle: hip flexion angle (rad, + = flexion), same shape.
        min_prominence_rad: absolute floor of the required peak prominence (rad).
        min_prominence_frac: required prominence as a fraction of the 5–95 % range of the angle.
        min_spacing_s: minimum time between two peaks (s).
        lowpass_hz: cut-off of the zero-phase low-pass applied before the search (Hz); None, or a value at or above
            the Nyquist frequency, disables it (so does a record of fewer than 30 samples).

    Returns:
        The :class:`Cycles` (empty arrays when there are fewer than two peaks).
    """
    tt = _time(t)
    x = _series("hip_angle", hip_angle, tt.size)
    empty = np.empty(0)
    if tt.size < 3:
        return Cycles(empty, empty, empty, empty, empty)
    if lowpass_hz is not None:
        xu, dt = _uniform(tt, x)
        if xu is not x:
            tt = tt[0] + dt * np.arange(xu.size)
        if xu.size >= 30 and 0.0 < lowpass_hz < 0.5 / dt:
            sos = sps.butter(4, lowpass_hz, btype="low", fs=1.0 / dt, output="sos")
            xu = sps.sosfiltfilt(sos, xu)
        x = xu
    lo, hi = np.percentile(x, [5.0, 95.0])
    prominence = max(float(min_prominence_rad), float(min_prominence_frac) * float(hi - lo))
    dt = float(np.median(np.diff(tt)))
    distance = max(1, math.ceil(min_spacing_s / dt - 1e-9))
    peaks, _ = sps.find_peaks(x, prominence=prominence, distance=distance)
    if peaks.size == 0:
        return Cycles(empty, empty, empty, empty, empty)
    pt, pv = _refine(tt, x, peaks)
    if peaks.size < 2:
        return Cycles(pt, pv, empty, empty, empty)
    troughs = np.array([a + int(np.argmin(x[a : b + 1])) for a, b in itertools.pairwise(peaks)])
    _, tv = _refine(tt, -x, troughs)
    tv = -tv
    roms = 0.5 * (pv[:-1] + pv[1:]) - tv
    return Cycles(pt, pv, tv, np.diff(pt), roms)


# ----------------------------------------------------------------------------------------------------------------------
# spectra
# ----------------------------------------------------------------------------------------------------------------------


def _uniform(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, float]:
    """``x`` on a uniform grid (linear interpolation if the sampling is not uniform to 1 %) and its step."""
    dts = np.diff(t)
    dt = float(np.median(dts))
    if np.max(np.abs(dts - dt)) <= 0.01 * dt:
        return x, dt
    grid = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    return np.interp(grid, t, x), dt


def _psd(t: np.ndarray, v: np.ndarray, window_s: float = WELCH_WINDOW_S) -> tuple[np.ndarray, np.ndarray]:
    vu, dt = _uniform(t, v)
    nper = min(vu.size, max(8, round(window_s / dt)))
    f, p = sps.welch(vu, fs=1.0 / dt, window="hann", nperseg=nper, noverlap=nper // 2, detrend="constant")
    return f, p


def _band(f: np.ndarray, p: np.ndarray, band: tuple[float, float]) -> float:
    lo, hi = band
    if f.size < 2 or hi > f[-1] + 1e-9:
        return math.nan
    df = float(f[1] - f[0])
    return float(np.sum(p[(f >= lo - 1e-9) & (f < hi - 1e-9)]) * df)


def _ratio(num: float, den: float) -> float:
    if not (math.isfinite(num) and math.isfinite(den)) or den <= 0.0:
        return math.nan
    return num / den


def band_power(t: ArrayLike, x: ArrayLike, band: tuple[float, float], *, window_s: float = WELCH_WINDOW_S) -> float:
    """Power of ``x`` in ``band`` (Hz, ``lo <= f < hi``) from a Welch PSD with ``window_s`` Hann windows.

    NaN if the record has fewer than 8 samples or the band reaches above the Nyquist frequency.
    """
    tt = _time(t)
    xx = _series("x", x, tt.size)
    if tt.size < 8:
        return math.nan
    f, p = _psd(tt, xx, window_s)
    return _band(f, p, band)


def freeze_index(t: ArrayLike, velocity: ArrayLike, *, window_s: float = WELCH_WINDOW_S) -> float:
    """Moore's freeze index of a velocity trace: power 3–8 Hz / power 0.5–3 Hz (NaN if undefined)."""
    tt = _time(t)
    v = _series("velocity", velocity, tt.size)
    if tt.size < 8:
        return math.nan
    f, p = _psd(tt, v, window_s)
    return _ratio(_band(f, p, FREEZE_BAND_HZ), _band(f, p, LOCOMOTOR_BAND_HZ))


def freeze_index_windows(
    t: ArrayLike, velocity: ArrayLike, *, window_s: float = WELCH_WINDOW_S, step_s: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """Freeze index over sliding windows (for comparing with logged freezing episodes).

    Each window of ``window_s`` (one Hann periodogram, i.e. Welch with a single segment) starts ``step_s`` after the
    previous one. Returns (window centre times (s), freeze index per window); empty if the record is shorter than
    one window.
    """
    tt = _time(t)
    v = _series("velocity", velocity, tt.size)
    if tt.size < 8 or tt[-1] - tt[0] < window_s:
        return np.empty(0), np.empty(0)
    vu, dt = _uniform(tt, v)
    nper = max(8, round(window_s / dt))
    hop = max(1, round(step_s / dt))
    centres, fis = [], []
    for s in range(0, vu.size - nper + 1, hop):
        f, p = sps.welch(vu[s : s + nper], fs=1.0 / dt, window="hann", nperseg=nper, detrend="constant")
        centres.append(tt[0] + (s + 0.5 * nper) * dt)
        fis.append(_ratio(_band(f, p, FREEZE_BAND_HZ), _band(f, p, LOCOMOTOR_BAND_HZ)))
    return np.asarray(centres), np.asarray(fis)


# ----------------------------------------------------------------------------------------------------------------------
# the episode summary
# ----------------------------------------------------------------------------------------------------------------------


def clinical_metrics(
    t: ArrayLike,
    hip_angle: ArrayLike,
    *,
    hip_velocity: ArrayLike | None = None,
    t_from: float | None = None,
    min_prominence_rad: float = 0.02,
    min_prominence_frac: float = 0.25,
    min_spacing_s: float = 0.3,
    lowpass_hz: float | None = 3.0,
) -> dict[str, float]:
    """Clinical gait metrics of one recorded hip trace.

    Args:
        t: sample times (s), 1-D, strictly increasing (50 Hz, the control rate, is enough).
        hip_angle: hip flexion angle (rad), same shape.
        hip_velocity: hip angular velocity (rad/s), same shape; default ``np.gradient(hip_angle, t)``.
        t_from: if given, only samples with ``t >= t_from`` are used (skip a start transient).
        min_prominence_rad: cycle detection (see :func:`detect_cycles`), as the next three.
        min_prominence_frac: cycle detection.
        min_spacing_s: cycle detection.
        lowpass_hz: cycle detection.

    Returns:
        ``{name: float}`` for ``METRIC_NAMES``: ``swing_period_s`` (mean cycle time, s), ``cadence_per_min``
        (60 / swing_period_s, swing cycles per minute), ``hip_rom_rad`` (mean per-cycle ROM, rad),
        ``cycle_time_cv`` (sample SD / mean of the cycle times, dimensionless), ``tremor_band_power`` (fraction of
        velocity power in 4–6 Hz relative to 0.5–12 Hz), ``freeze_index`` (3–8 Hz / 0.5–3 Hz velocity power) and
        ``n_cycles`` (complete cycles found). Cycle metrics are NaN with fewer than 2 cycles; spectral metrics are
        NaN for a motionless or too short record.

    Raises:
        ValueError: bad shapes, non-finite samples or non-increasing ``t`` (the message names the argument).
    """
    tt = _time(t)
    x = _series("hip_angle", hip_angle, tt.size)
    v = None if hip_velocity is None else _series("hip_velocity", hip_velocity, tt.size)
    if t_from is not None:
        keep = tt >= float(t_from)
        tt, x = tt[keep], x[keep]
        v = None if v is None else v[keep]
    nan = math.nan
    out = dict.fromkeys(METRIC_NAMES, nan)
    out["n_cycles"] = 0.0
    if tt.size < 3:
        return out
    cyc = detect_cycles(
        tt,
        x,
        min_prominence_rad=min_prominence_rad,
        min_prominence_frac=min_prominence_frac,
        min_spacing_s=min_spacing_s,
        lowpass_hz=lowpass_hz,
    )
    out["n_cycles"] = float(cyc.n_cycles)
    if cyc.n_cycles >= MIN_CYCLES:
        period = float(np.mean(cyc.cycle_times))
        out["swing_period_s"] = period
        out["cadence_per_min"] = 60.0 / period
        out["hip_rom_rad"] = float(np.mean(cyc.roms))
        out["cycle_time_cv"] = float(np.std(cyc.cycle_times, ddof=1) / period)
    vel = None if tt.size < 8 else (np.gradient(x, tt) if v is None else v)
    if vel is not None and np.ptp(vel) >= MOTIONLESS_RAD_S:
        f, p = _psd(tt, vel)
        out["tremor_band_power"] = _ratio(_band(f, p, TREMOR_BAND_HZ), _band(f, p, TREMOR_REFERENCE_BAND_HZ))
        out["freeze_index"] = _ratio(_band(f, p, FREEZE_BAND_HZ), _band(f, p, LOCOMOTOR_BAND_HZ))
    return out
