"""The borrowed views of nms_gym._borrow: same data, shape and strides as the array they view, writes go through."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from nms_gym._borrow import borrow


@nb.njit
def _write_through(a, v):
    b = borrow(a)
    b[1, 2] = v
    return b.shape[0], b.shape[1], b.strides[0], b.strides[1], b[0, 0]


@nb.njit
def _sum_borrowed(a):
    s = 0.0
    for _ in range(3):  # the view passed on and chosen at run time, as in the closed loop
        b = borrow(a) if s >= 0.0 else a
        s += b.sum()
    return s


def test_borrow_views_the_same_memory():
    a = np.arange(12.0).reshape(3, 4)
    assert _write_through(a, -7.5) == (3, 4, 32, 8, 0.0)
    assert a[1, 2] == -7.5
    np.testing.assert_array_equal(_sum_borrowed(a), 3 * a.sum())


def test_borrow_of_a_non_array_is_a_typing_error():
    @nb.njit
    def f(x):
        return borrow(x)

    with pytest.raises(nb.core.errors.TypingError):
        f(1.0)
