"""Branch-free elementary functions that LLVM can vectorise.

The compiled kernels of :mod:`nms_gym.body` and :mod:`nms_gym.neural` are written over *lanes*: every stage is a
loop over a block of states (the last array axis), so that LLVM's loop vectoriser computes several states per
instruction. A call of libm's ``exp``/``sin``/``cos``/``tanh`` inside such a loop stops the vectoriser (numba's
pip build has no vector math library), so the kernels use the functions below instead: plain arithmetic, selects
instead of branches (LLVM inlines them into the lane loops).

Accuracy (checked in ``tests/test_vmath.py`` against libm): :func:`vexp` and :func:`vsincos` within 2 ulp over
their whole domains; :func:`vtanh` and :func:`vlogistic` within 4e-16 absolute. A lane loop gives the same bits
as one call per element (``tests/test_vmath.py``). Special values: ``vexp`` returns
+inf above 709 and 0 below -708 (where libm would return a subnormal); ``vsincos`` returns NaN for
``|x| > 1e5`` rad (no physical angle of the models gets there; a diverging state is reported rather than given
a meaningless sine); NaN propagates through all of them.
"""

from __future__ import annotations

import numba as nb
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

__all__ = ["lane", "vexp", "vlogistic", "vsincos", "vtanh"]


@intrinsic
def _bits(typingctx, x):
    """The IEEE-754 bit pattern of a float64, as int64."""
    sig = types.int64(types.float64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return sig, codegen


@intrinsic
def _from_bits(typingctx, k):
    """The float64 whose bit pattern is the int64 ``k``."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return sig, codegen


@intrinsic
def lane(typingctx, b):
    """The lane loop's index as an unsigned integer: numba then skips the negative-index wrap-around test,
    which otherwise keeps LLVM from vectorising the loop. (An intrinsic, not an inlined function: hundreds of call
    sites, and numba's IR inlining copies the callee's IR at each, which dominated the kernels' compile time.)"""
    if not isinstance(b, types.Integer):
        return None
    sig = types.uint64(b)

    def codegen(context, builder, signature, args):
        return context.cast(builder, args[0], signature.args[0], types.uint64)

    return sig, codegen


_ROUND = 6755399441055744.0  # 1.5 * 2**52: (x + _ROUND) - _ROUND rounds x to the nearest integer, |x| < 2**51
_LOG2E = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01  # ln 2 split so that k * _LN2_HI is exact for |k| < 2**11 (fdlibm)
_LN2_LO = 1.90821492927058770002e-10
_EXP_HI = 709.0  # above: +inf (exp(709.79) overflows; the 0.79 gap is accepted)
_EXP_LO = -708.0  # below: 0 (libm would return a subnormal)
# Taylor coefficients 1/n! for n = 2 .. 13 (|r| <= ln2 / 2: truncation error < 1e-17 relative)
_E13, _E12, _E11, _E10 = 1.0 / 6227020800.0, 1.0 / 479001600.0, 1.0 / 39916800.0, 1.0 / 3628800.0
_E9, _E8, _E7, _E6 = 1.0 / 362880.0, 1.0 / 40320.0, 1.0 / 5040.0, 1.0 / 720.0
_E5, _E4, _E3, _E2 = 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5


@nb.njit(error_model="numpy")
def vexp(x: float) -> float:
    """e**x: x = k ln2 + r with |r| <= ln2/2, e**r by its Taylor polynomial, times 2**k built from bits."""
    xc = _EXP_HI if x > _EXP_HI else x  # (written so that NaN passes: comparisons with NaN are false)
    xc = _EXP_LO if xc < _EXP_LO else xc
    t = xc * _LOG2E + _ROUND
    kd = t - _ROUND
    k = _bits(t) - _bits(_ROUND)  # the integer kd, read from the mantissa bits of t
    r = (xc - kd * _LN2_HI) - kd * _LN2_LO
    # Estrin's scheme (depth 4 instead of Horner's 13: the scalar kernels are latency-bound)
    r2 = r * r
    r4 = r2 * r2
    q0 = (1.0 + r) + (_E2 + _E3 * r) * r2
    q1 = (_E4 + _E5 * r) + (_E6 + _E7 * r) * r2
    q2 = (_E8 + _E9 * r) + (_E10 + _E11 * r) * r2
    q3 = _E12 + _E13 * r
    p = (q0 + q1 * r4) + (q2 + q3 * r4) * (r4 * r4)
    y = p * _from_bits((k + 1023) << 52)
    y = 0.0 if x < _EXP_LO else y
    return y if not (x > _EXP_HI) else float("inf")


_2_OVER_PI = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00  # pi/2 in three parts (fdlibm): k * part is exact for |k| < 2**20
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
_TRIG_MAX = 1.0e5  # rad


@nb.njit(error_model="numpy")
def vsincos(x: float) -> tuple[float, float]:
    """(sin x, cos x): x = k pi/2 + y with |y| <= pi/4 (three-part Cody–Waite), fdlibm's minimax kernels on y,
    quadrant from the bits of k."""
    t = x * _2_OVER_PI + _ROUND
    kd = t - _ROUND
    q = _bits(t) - _bits(_ROUND)
    y = ((x - kd * _PIO2_1) - kd * _PIO2_2) - kd * _PIO2_3
    z = y * y
    v = z * y
    s = y + v * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    rc = z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + z * rc)
    odd = (q & 1) == 1
    sn = c if odd else s
    cs = s if odd else c
    sn = -sn if (q & 2) == 2 else sn
    cs = -cs if ((q + 1) & 2) == 2 else cs
    big = not (abs(x) <= _TRIG_MAX)
    return (float("nan") if big else sn), (float("nan") if big else cs)


@nb.njit(error_model="numpy")
def vtanh(x: float) -> float:
    """tanh x = sign(x) (1 - 2 / (e**(2|x|) + 1)); absolute error below 4e-16 (relative error grows as |x| -> 0,
    where the result is added to O(1) terms in every use here)."""
    a = abs(x)
    r = 1.0 - 2.0 / (vexp(2.0 * a) + 1.0)
    return -r if x < 0.0 else r


@nb.njit(error_model="numpy")
def vlogistic(x: float) -> float:
    """1 / (1 + e**-x) without overflow: e**-|x| / (1 + e**-|x|) for x < 0."""
    z = vexp(-abs(x))
    return (1.0 if x >= 0.0 else z) / (1.0 + z)
