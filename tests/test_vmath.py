"""The branch-free elementary functions of the lane kernels against libm (numpy), special values, and that a
vectorised lane loop gives the same bits as one call per element."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from nms_gym._vmath import lane, vexp, vlogistic, vsincos, vtanh


@nb.njit(error_model="numpy")
def _lanes(kind, x, o1, o2):  # a lane loop over the whole array (vectorised by LLVM)
    for b0 in range(x.shape[0]):
        b = lane(b0)
        if kind == 0:
            o1[b] = vexp(x[b])
        elif kind == 1:
            o1[b], o2[b] = vsincos(x[b])
        elif kind == 2:
            o1[b] = vtanh(x[b])
        else:
            o1[b] = vlogistic(x[b])


@nb.njit(error_model="numpy")
def _one(kind, x):  # one element, scalar code
    if kind == 0:
        return vexp(x), 0.0
    if kind == 1:
        return vsincos(x)
    if kind == 2:
        return vtanh(x), 0.0
    return vlogistic(x), 0.0


def _run(kind: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    o1, o2 = np.zeros_like(x), np.zeros_like(x)
    _lanes(kind, x, o1, o2)
    return o1, o2


RNG = np.random.default_rng(1)


def test_exp_within_2_ulp_and_special_values():
    x = np.concatenate([RNG.uniform(-708.0, 709.0, 100_000), RNG.uniform(-5.0, 5.0, 100_000)])
    got, _ = _run(0, x)
    ref = np.exp(x)
    normal = ref > np.finfo(float).tiny
    ulp = np.abs(got[normal] - ref[normal]) / np.spacing(ref[normal])
    assert ulp.max() <= 2.0
    special = np.array([np.nan, np.inf, -np.inf, 0.0, -0.0, 710.0, -710.0])
    got, _ = _run(0, special)
    assert np.isnan(got[0])
    np.testing.assert_array_equal(got[1:], [np.inf, 0.0, 1.0, 1.0, np.inf, 0.0])


def test_sincos_within_2_ulp_and_nan_outside_domain():
    x = np.concatenate([RNG.uniform(-1e5, 1e5, 100_000), RNG.uniform(-7.0, 7.0, 100_000)])
    s, c = _run(1, x)
    for got, ref in ((s, np.sin(x)), (c, np.cos(x))):
        assert np.abs(got - ref).max() <= 2.3e-16
        big = np.abs(ref) > 1e-3
        assert (np.abs(got[big] - ref[big]) / np.spacing(np.abs(ref[big]))).max() <= 2.0
    s, c = _run(1, np.array([np.nan, np.inf, 2e5, -2e5]))
    assert np.isnan(s).all() and np.isnan(c).all()  # a diverging angle is reported, not given a sine


@pytest.mark.parametrize(("kind", "ref"), [(2, np.tanh), (3, lambda x: 0.5 * (1.0 + np.tanh(0.5 * x)))])
def test_tanh_and_logistic_absolute_error(kind, ref):
    x = np.concatenate([RNG.uniform(-40.0, 40.0, 100_000), RNG.uniform(-800.0, 800.0, 10_000), [0.0, -0.0]])
    got, _ = _run(kind, x)
    assert np.abs(got - ref(x)).max() <= 4e-16
    assert np.all((got >= -1.0) & (got <= 1.0))
    got, _ = _run(kind, np.array([np.nan, np.inf, -np.inf]))
    assert np.isnan(got[0])
    np.testing.assert_array_equal(got[1:], [1.0, -1.0] if kind == 2 else [1.0, 0.0])


@pytest.mark.parametrize("kind", [0, 1, 2, 3])
def test_lane_loop_equals_scalar_calls_bit_for_bit(kind):
    x = RNG.uniform(-20.0, 20.0, 1003)  # not a multiple of the vector width: vector body and remainder
    o1, o2 = _run(kind, x)
    one = np.array([_one(kind, v) for v in x])
    np.testing.assert_array_equal(o1, one[:, 0])
    np.testing.assert_array_equal(o2, one[:, 1])
