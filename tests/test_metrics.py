"""Tests of nms_gym.metrics on synthetic hip traces with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nms_gym.metrics import (
    METRIC_NAMES,
    band_power,
    clinical_metrics,
    detect_cycles,
    freeze_index,
    freeze_index_windows,
)

FS = 50.0  # Hz, the control rate


def _t(duration: float, fs: float = FS) -> np.ndarray:
    return np.arange(0.0, duration, 1.0 / fs)


def test_sinusoid_known_period_and_rom():
    t = _t(60.0)
    period, amp = 1.154, 0.36
    m = clinical_metrics(t, 0.05 + amp * np.sin(2 * np.pi * t / period))
    assert list(m) == list(METRIC_NAMES)
    assert m["swing_period_s"] == pytest.approx(period, rel=1e-4)
    assert m["cadence_per_min"] == pytest.approx(60.0 / period, rel=1e-4)
    assert m["hip_rom_rad"] == pytest.approx(2 * amp, rel=1e-3)
    assert m["cycle_time_cv"] < 1e-3
    assert m["n_cycles"] == pytest.approx(math.floor(60.0 / period) - 1, abs=1)
    assert m["tremor_band_power"] < 1e-3 and m["freeze_index"] < 0.1


def test_50hz_is_enough():
    period, amp = 0.93, 0.3
    fine = clinical_metrics(_t(40.0, 1000.0), amp * np.sin(2 * np.pi * _t(40.0, 1000.0) / period))
    coarse = clinical_metrics(_t(40.0), amp * np.sin(2 * np.pi * _t(40.0) / period))
    for key in ("swing_period_s", "hip_rom_rad"):
        assert coarse[key] == pytest.approx(fine[key], rel=1e-3)
    assert coarse["cycle_time_cv"] < 1e-3


def _ou_phase_trace(cv_sd: float, seed: int, duration: float = 300.0):
    """A cosine whose log-frequency follows an OU process (tau 2.3 s); returns t, x and the true cycle times."""
    rng = np.random.default_rng(seed)
    dt = 1.0 / FS
    n = int(duration / dt)
    a = math.exp(-dt / 2.3)
    x = np.empty(n)
    x[0] = cv_sd * rng.standard_normal()
    for i in range(1, n):
        x[i] = a * x[i - 1] + cv_sd * math.sqrt(1 - a * a) * rng.standard_normal()
    f = np.exp(x) / 1.154
    phase = np.concatenate([[0.0], np.cumsum(f[:-1] * dt)])
    t = np.arange(n) * dt
    crossings = np.interp(np.arange(1, int(phase[-1])), phase, t)  # peaks of cos(2 pi phase)
    return t, 0.35 * np.cos(2 * np.pi * phase), np.diff(crossings)


def test_jittered_cycle_times_known_cv():
    t, x, true_cycles = _ou_phase_trace(0.04, seed=1)
    true_cv = np.std(true_cycles, ddof=1) / np.mean(true_cycles)
    assert 0.02 < true_cv < 0.06
    m = clinical_metrics(t, x)
    assert m["cycle_time_cv"] == pytest.approx(true_cv, rel=0.02)
    assert m["swing_period_s"] == pytest.approx(np.mean(true_cycles), rel=1e-3)
    assert m["n_cycles"] == pytest.approx(true_cycles.size, abs=1)


def test_piecewise_cycle_times_known_cv():
    rng = np.random.default_rng(4)
    cycles = rng.normal(1.0, 0.03, 300)
    edges = np.concatenate([[0.0], np.cumsum(cycles)])
    t = _t(edges[-1])
    k = np.searchsorted(edges, t, side="right") - 1
    x = 0.3 * np.cos(2 * np.pi * (k + (t - edges[k]) / cycles[k]))
    true_cv = np.std(cycles[1:-1], ddof=1) / np.mean(cycles[1:-1])
    assert clinical_metrics(t, x, lowpass_hz=None)["cycle_time_cv"] == pytest.approx(true_cv, rel=0.05)
    assert clinical_metrics(t, x)["cycle_time_cv"] == pytest.approx(true_cv, rel=0.15)  # frequency jumps at peaks


def test_tremor_component_raises_tremor_power_not_cycles():
    t = _t(60.0)
    walk = 0.35 * np.sin(2 * np.pi * t / 1.154)
    base = clinical_metrics(t, walk)
    trem = clinical_metrics(t, walk + 0.02 * np.sin(2 * np.pi * 5.0 * t))
    assert trem["tremor_band_power"] > 10 * base["tremor_band_power"] and trem["tremor_band_power"] > 0.05
    assert trem["n_cycles"] == base["n_cycles"]  # the tremor is not counted as cycles
    assert trem["cycle_time_cv"] < 2e-3  # nor does it move the flexion peaks
    assert trem["hip_rom_rad"] == pytest.approx(base["hip_rom_rad"], rel=1e-3)


def test_freeze_index_bands():
    t = _t(20.0)
    rng = np.random.default_rng(0)
    noise = 0.01 * rng.standard_normal(t.size)
    freeze = 0.02 * np.sin(2 * np.pi * 5.0 * t) + 0.01 * np.sin(2 * np.pi * 1.0 * t) + noise * 0.1
    walking = 0.35 * np.sin(2 * np.pi * 1.0 * t) + noise * 0.1
    m_freeze = clinical_metrics(t, freeze)
    m_walk = clinical_metrics(t, walking)
    assert m_freeze["freeze_index"] > 2.3
    assert m_walk["freeze_index"] < 1.0
    v = np.gradient(freeze, t)
    assert freeze_index(t, v) == pytest.approx(m_freeze["freeze_index"])
    assert clinical_metrics(t, freeze, hip_velocity=v)["freeze_index"] == pytest.approx(m_freeze["freeze_index"])


def test_freeze_index_windows_locate_a_freeze():
    t = _t(40.0)
    x = np.where((t >= 15.0) & (t < 25.0), 0.02 * np.sin(2 * np.pi * 5.0 * t), 0.35 * np.sin(2 * np.pi * 1.0 * t))
    centres, fi = freeze_index_windows(t, np.gradient(x, t), window_s=4.0, step_s=1.0)
    inside = (centres > 17.5) & (centres < 22.5)
    outside = (centres < 12.5) | (centres > 27.5)
    assert inside.any() and outside.any()
    assert np.all(fi[inside] > 2.3) and np.all(fi[outside] < 1.0)


def test_band_power_of_a_sinusoid():
    t = _t(40.0)
    amp = 0.5
    p = band_power(t, amp * np.sin(2 * np.pi * 5.0 * t), (4.0, 6.0))
    assert p == pytest.approx(amp**2 / 2, rel=0.02)  # Parseval: mean square of the sinusoid
    assert math.isnan(band_power(t, np.sin(t), (20.0, 30.0)))  # above Nyquist (25 Hz)


def test_undefined_values_are_nan():
    t = _t(30.0)
    flat = clinical_metrics(t, np.full(t.size, 0.1))
    assert flat["n_cycles"] == 0.0
    assert all(math.isnan(flat[k]) for k in METRIC_NAMES if k != "n_cycles")
    one = clinical_metrics(_t(2.9), 0.3 * np.cos(2 * np.pi * _t(2.9) / 1.154))  # inner peaks at 1.15 s and 2.31 s
    assert one["n_cycles"] == 1.0 and math.isnan(one["swing_period_s"]) and math.isnan(one["cycle_time_cv"])
    tiny = clinical_metrics([0.0, 0.02], [0.0, 0.1])
    assert tiny["n_cycles"] == 0.0 and math.isnan(tiny["freeze_index"])
    assert detect_cycles(t, np.zeros(t.size)).n_cycles == 0


def test_t_from_skips_a_transient():
    t = _t(40.0)
    x = np.where(t < 10.0, 0.05 * np.sin(2 * np.pi * 0.3 * t), 0.35 * np.sin(2 * np.pi * t / 1.154))
    m = clinical_metrics(t, x, t_from=10.0)
    assert m["swing_period_s"] == pytest.approx(1.154, rel=1e-3) and m["cycle_time_cv"] < 1e-3


def test_bad_input_names_the_argument():
    t = _t(10.0)
    x = np.sin(t)
    with pytest.raises(ValueError, match=r"^t:"):
        clinical_metrics(t.reshape(2, -1), x)
    with pytest.raises(ValueError, match=r"^hip_angle:"):
        clinical_metrics(t, x[:-1])
    with pytest.raises(ValueError, match=r"^hip_angle:.*non-finite"):
        clinical_metrics(t, np.where(t > 5, np.nan, x))
    with pytest.raises(ValueError, match=r"^hip_velocity:"):
        clinical_metrics(t, x, hip_velocity=x[:10])
    with pytest.raises(ValueError, match=r"^hip_velocity:.*non-finite"):
        clinical_metrics(t, x, hip_velocity=np.full(t.size, np.inf))
    with pytest.raises(ValueError, match=r"^t:.*increasing"):
        clinical_metrics(t[::-1], x)
    with pytest.raises(ValueError, match=r"^t:.*non-finite"):
        clinical_metrics(np.where(t > 1, np.nan, t), x)
    with pytest.raises(ValueError, match=r"^hip_angle:"):
        clinical_metrics(t, ["a"] * t.size)
