"""Tests of nms_gym.signals on synthetic signals with known periods and lags."""

from __future__ import annotations

import numpy as np
import pytest

from nms_gym.signals import is_oscillating, periods, phase_lag, phase_lags, upcrossings


def test_upcrossings_of_a_sine_are_exact_multiples_of_the_period() -> None:
    t = np.linspace(0.0, 10.0, 10001)
    x = np.sin(2 * np.pi * 0.8 * t - 0.3)
    up = upcrossings(t, x)
    expected = (0.3 / (2 * np.pi) + np.arange(8)) / 0.8
    np.testing.assert_allclose(up, expected[expected <= 10.0], atol=1e-6)


def test_upcrossings_of_a_level_and_interpolation() -> None:
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    x = np.array([0.0, 2.0, 0.0, 2.0, 2.0])
    np.testing.assert_allclose(upcrossings(t, x, level=0.5), [0.25, 2.25])
    assert upcrossings(t, np.full(5, 3.0)).size == 0
    assert upcrossings(t, [0.0, np.nan, 1.0, -1.0, 1.0], level=0.5).size == 1
    with pytest.raises(ValueError, match="same length"):
        upcrossings(t, x[:3])


def test_periods_with_discard_and_t_from() -> None:
    t = np.linspace(0.0, 20.0, 20001)
    freq = np.where(t < 5.0, 1.0, 0.5)  # a transient at 1 Hz, then 0.5 Hz (continuous phase)
    phase = 2 * np.pi * np.cumsum(freq) * (t[1] - t[0])
    x = np.sin(phase)
    p = periods(t, x, t_from=6.0)
    np.testing.assert_allclose(p, 2.0, rtol=1e-3)
    all_p = periods(t, x)
    assert all_p[0] == pytest.approx(1.0, rel=1e-3)
    assert periods(t, x, discard=5).size == all_p.size - 5
    with pytest.raises(ValueError):
        periods(t, x, discard=-1)


@pytest.mark.parametrize("lag", [0.1, 0.25, 0.5, 0.73, 0.98])
def test_phase_lag_of_shifted_sines(lag: float) -> None:
    t = np.linspace(0.0, 12.0, 24001)
    f = 1.25
    ref = np.sin(2 * np.pi * f * t)
    other = np.sin(2 * np.pi * f * (t - lag / f))
    assert phase_lag(t, ref, other) == pytest.approx(lag, abs=1e-3)
    lags = phase_lags(t, ref, other, t_from=2.0)
    assert lags.size >= 10 and np.all((lags >= 0.0) & (lags < 1.0))


def test_phase_lag_wraps_around_zero() -> None:
    t = np.linspace(0.0, 10.0, 20001)
    ref = np.sin(2 * np.pi * t)
    # alternate lags 0.995 and 0.005 by jittering the other signal: the circular mean is ~0, not 0.5
    other = np.sin(2 * np.pi * (t + 0.005 * np.sign(np.sin(np.pi * t + 0.1))))
    lag = phase_lag(t, ref, other)
    assert min(lag, 1.0 - lag) < 0.01
    assert np.isnan(phase_lag(t, ref, np.zeros_like(t)))


def test_is_oscillating() -> None:
    t = np.linspace(0.0, 20.0, 20001)
    assert is_oscillating(t, 3.0 + np.sin(2 * np.pi * t))  # offset signal: the level defaults to the midrange
    assert not is_oscillating(t, np.full_like(t, 4.5))  # plateau
    assert not is_oscillating(t, 1.0 - np.exp(-t))  # monotone approach
    assert not is_oscillating(t, np.exp(-0.75 * t) * np.sin(2 * np.pi * 0.8 * t))  # dying ringing
    assert not is_oscillating(t, np.sin(2 * np.pi * 0.05 * t))  # too few cycles in the tail
    assert not is_oscillating(t, 1e-4 * np.sin(2 * np.pi * t))  # below the amplitude threshold
    assert is_oscillating(t, 1e-4 * np.sin(2 * np.pi * t), min_ptp=1e-5)
    assert is_oscillating(t, (1 + 0.02 * t) * np.sin(2 * np.pi * t))  # growing towards a cycle
    bad = np.sin(2 * np.pi * t)
    bad[-10] = np.nan
    assert not is_oscillating(t, bad)
    with pytest.raises(ValueError):
        is_oscillating(t, bad, tail=0.0)
