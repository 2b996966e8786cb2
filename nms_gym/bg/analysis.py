"""Measurements on simulated basal-ganglia rates: spectra, beta power, oscillation onset, selection.

Conventions (used by the experiment, the tests and the metrics file):

* the STN signal is the channel mean of the STN somatic rate (a population / LFP-like signal), after discarding
  the first ``t_start`` seconds;
* spectra are Welch estimates (Hann window, 1-s segments, half overlap, mean removed): power spectral density in
  (spikes/s)²/Hz, 1-Hz resolution;
* beta power is the PSD integrated over 13–30 Hz (trapezoid), in (spikes/s)²;
* a sustained oscillation is a peak-to-peak STN swing above ``amplitude_tol`` (1 spikes/s) in the last second of a
  noise-free run started with a brief cortical kick.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from scipy.optimize import brentq
from scipy.signal import butter, hilbert, sosfiltfilt, welch

from nms_gym.bg.circuit import linear_stability, simulate_bg
from nms_gym.bg.params import BGParams

__all__ = [
    "BETA_BAND",
    "band_power",
    "beta_bursts",
    "beta_power",
    "hopf_dopamine",
    "oscillation_amplitude",
    "oscillation_onset_dopamine",
    "peak_frequency",
    "selection_metrics",
    "stn_spectrum",
]

BETA_BAND = (13.0, 30.0)
"""The beta band (Hz)."""


def stn_spectrum(
    t: np.ndarray, rates: Mapping[str, np.ndarray], t_start: float = 1.0, segment_s: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Welch PSD of the channel-mean STN rate after ``t_start`` s: ``(f in Hz, PSD in (spikes/s)²/Hz)``."""
    dt = float(t[1] - t[0])
    x = np.asarray(rates["STN"], dtype=np.float64)
    x = x.mean(axis=1) if x.ndim == 2 else x
    x = x[t >= t_start]
    nper = min(round(segment_s / dt), x.size)
    if nper < 8:
        raise ValueError(f"t_start: too little signal after {t_start} s for a spectrum")
    f, p = welch(x, fs=1.0 / dt, window="hann", nperseg=nper, noverlap=nper // 2, detrend="constant")
    return f, p


def band_power(f: np.ndarray, p: np.ndarray, band: tuple[float, float] = BETA_BAND) -> float:
    """PSD ``p`` integrated over ``band`` (Hz), trapezoid rule: (spikes/s)²."""
    m = (f >= band[0]) & (f <= band[1])
    return float(np.trapezoid(p[m], f[m]))


def beta_bursts(
    t: np.ndarray,
    x: np.ndarray,
    t_start: float = 1.0,
    half_width_hz: float = 3.0,
    smooth_s: float = 0.2,
    percentile: float = 75.0,
) -> dict[str, float]:
    """Beta bursts of a signal (e.g. the channel-mean STN rate), after Tinkhauser et al. 2017 (Brain 140:1053)
    [unverified: the method as commonly described]: band-pass ±``half_width_hz`` around the beta peak (Welch, 13–30 Hz),
    Hilbert amplitude envelope smoothed by a ``smooth_s`` moving average, bursts = the runs of the envelope above its
    ``percentile``-th percentile.

    Returns ``peak_hz``, ``envelope_cv`` (sd / mean of the smoothed envelope: 0 for a sustained oscillation of constant
    amplitude, about 0.5 for noise-driven waxing and waning), ``median_burst_s`` and ``bursts_per_s``."""
    x = np.asarray(x, dtype=np.float64)
    x = x.mean(axis=1) if x.ndim == 2 else x
    keep = t >= t_start
    y = x[keep]
    fs = 1.0 / float(t[1] - t[0])
    f, p = stn_spectrum(t[keep], {"STN": y}, t_start)
    pk = peak_frequency(f, p, BETA_BAND)
    sos = butter(2, (pk - half_width_hz, pk + half_width_hz), btype="bandpass", fs=fs, output="sos")
    env = np.abs(hilbert(sosfiltfilt(sos, y - y.mean())))
    n = max(1, round(smooth_s * fs))
    env = np.convolve(env, np.ones(n) / n, mode="same")
    above = np.concatenate([[0], (env > np.percentile(env, percentile)).astype(np.int8), [0]])
    edges = np.diff(above)
    dur = (np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)) / fs
    span = y.size / fs
    return {
        "peak_hz": float(pk),
        "envelope_cv": float(env.std() / env.mean()),
        "median_burst_s": float(np.median(dur)) if dur.size else 0.0,
        "bursts_per_s": float(dur.size / span),
    }


def peak_frequency(f: np.ndarray, p: np.ndarray, band: tuple[float, float] = (2.0, 100.0)) -> float:
    """Frequency (Hz) of the PSD maximum within ``band`` (default 2–100 Hz, wider than beta on purpose)."""
    m = (f >= band[0]) & (f <= band[1])
    return float(f[m][np.argmax(p[m])])


def beta_power(t: np.ndarray, rates: Mapping[str, np.ndarray], t_start: float = 1.0) -> float:
    """STN beta-band (13–30 Hz) power of a run, (spikes/s)²."""
    f, p = stn_spectrum(t, rates, t_start)
    return band_power(f, p)


def oscillation_amplitude(t: np.ndarray, x: np.ndarray, window_s: float = 1.0) -> float:
    """Peak-to-peak of ``x`` (channel mean when 2-D) over the last ``window_s`` seconds."""
    x = np.asarray(x, dtype=np.float64)
    x = x.mean(axis=1) if x.ndim == 2 else x
    w = t >= t[-1] - window_s
    return float(np.max(x[w]) - np.min(x[w]))


def _kicked_amplitude(params: BGParams, t_end: float, dt: float) -> float:
    quiet = params.replace(noise_sd=0.0)
    c0 = params.cortex_rate

    def cortex(t: float) -> float:
        return c0 + 5.0 if 0.1 <= t < 0.12 else c0  # a 20-ms, +5 spikes/s cortical kick

    t, r = simulate_bg(quiet, t_end, dt, cortex=cortex)
    return oscillation_amplitude(t, r["STN"])


def oscillation_onset_dopamine(
    params: BGParams | None = None,
    t_end: float = 6.0,
    dt: float = 0.0005,
    amplitude_tol: float = 1.0,
    tol: float = 0.005,
) -> float:
    """Highest dopamine level with a sustained (noise-free) STN oscillation, by bisection to ``tol``.

    A run is oscillating when the STN swing in its last second exceeds ``amplitude_tol`` (spikes/s) after a 20-ms
    cortical kick at 0.1 s. Returns NaN when dopamine 0 does not oscillate, 1.0 when dopamine 1 already does.
    """
    p = BGParams() if params is None else params

    def osc(d: float) -> bool:
        return _kicked_amplitude(p.replace(dopamine=d), t_end, dt) > amplitude_tol

    if not osc(0.0):
        return math.nan
    if osc(1.0):
        return 1.0
    lo, hi = 0.0, 1.0  # lo oscillates, hi does not
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if osc(mid) else (lo, mid)
    return lo


def hopf_dopamine(params: BGParams | None = None) -> float:
    """Dopamine level where the linearised STN–GPe loop crosses its oscillation threshold (margin = 1).

    Returns NaN if the margin does not cross 1 between dopamine 0 and 1.
    """
    p = BGParams() if params is None else params

    def g(d: float) -> float:
        return linear_stability(p.replace(dopamine=d)).margin - 1.0

    a, b = g(0.0), g(1.0)
    if a * b > 0.0:
        return math.nan
    return float(brentq(g, 0.0, 1.0, xtol=1e-6))


def selection_metrics(t: np.ndarray, rates: Mapping[str, np.ndarray], t_start: float = 0.5) -> dict[str, float]:
    """Selection of channel 0 (the salient one) over channel 1 from GPi rates after ``t_start``.

    Returns the mean GPi of both channels (spikes/s), their difference ``contrast = GPi_1 − GPi_0`` (> 0 when
    channel 0 is disinhibited), the relative contrast (contrast / mean GPi of channel 1), and the fraction of samples
    in which GPi_0 < GPi_1.
    """
    g = np.asarray(rates["GPi"])[t >= t_start]
    g0, g1 = g[:, 0], g[:, 1]
    return {
        "gpi_selected": float(g0.mean()),
        "gpi_other": float(g1.mean()),
        "contrast": float(g1.mean() - g0.mean()),
        "relative_contrast": float((g1.mean() - g0.mean()) / g1.mean()),
        "fraction_selected": float(np.mean(g0 < g1)),
    }
