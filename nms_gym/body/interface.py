"""The body interface: what compiled code built over a body model (the closed loop) may ask of it.

A body model is a *handle type* — a ``typing.NamedTuple`` class holding the body's packed parameters — registered
with a :class:`BodyKernels` bundle of its compiled kernels. Compiled code takes a handle as an argument and calls the
stub functions below on it; numba resolves each stub, at compile time, to the kernel of the handle's registered
model (``numba.extending.overload``), so the caller is compiled (and cached) once per body model and is never edited
when a model or a variant is added. gait2de registers :class:`nms_gym.body.kernels.Gait2deHandle`; a variant that
differs only in its parameters (a held trunk, no ground contact) is the same model with other packed parameters.

The contract, for a block of ``nl`` states stored as the columns ("lanes") of 2-D arrays (rows = entries):

* state ``X`` (``nx`` rows, the body's first; the caller may append rows of its own below them), excitations
  ``U`` (``nu`` rows), loads ``MM`` (read only when ``has_M``), ``AG`` (one row: each lane's gain on the body's
  external aid, 1 = as packed; a model without one ignores it), outputs ``OUT`` (``nout`` rows; the first ``nx``
  are dx/dt, rows ``o_force .. o_force + nu - 1`` the actuator forces), ``JD`` (``njd`` rows of Jacobian data for the
  integrator's W), ``WS`` (``nwork`` work rows), ``BAD`` (one row: 0 where the lane's inputs are finite, NaN where
  not);
* :func:`body_eval` evaluates the model (``full`` False: the actuator outputs only), :func:`body_eval1` the same
  for one lane as scalar code (it must give bit-identical results);
* :func:`body_ros2_stage` performs one ROS2 stage (W solve and update) over rows ``0 .. ny-1``, treating rows
  beyond ``nx`` as explicit.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from numba.core import types
from numba.extending import overload

from .._borrow import borrow

__all__ = [
    "BodyKernels",
    "BodySizes",
    "body_borrowed",
    "body_eval",
    "body_eval1",
    "body_kernels",
    "body_ros2_stage",
    "body_sizes",
    "register_body",
]


class BodyKernels(NamedTuple):
    """A body model's compiled kernels and block sizes (see the module docstring for the array contract)."""

    nx: int  # state rows
    nu: int  # excitation (actuator) rows
    nout: int  # output rows of one evaluation (dx/dt first)
    o_force: int  # first output row of the actuator forces
    njd: int  # rows of the Jacobian data an evaluation gives the W solve
    nwork: int  # work rows
    eval_lanes: Callable[..., Any]  # (X, U, MM, has_M, AG, P, OUT, JD, want_jd, WS, BAD, nl, full) -> None
    eval_lane1: Callable[..., Any]  # the same, called with nl = 1 (scalar code)
    ros2_stage: Callable[..., Any]  # (stage, Y, F, K1, Y2, R, JD, P, h, nl, ny, ACC) -> None


class BodySizes(NamedTuple):
    """The block sizes of a body model (what :func:`body_sizes` returns in compiled code)."""

    nx: int
    nu: int
    nout: int
    o_force: int
    njd: int
    nwork: int


_REGISTRY: dict[type, BodyKernels] = {}


def register_body(handle_type: type, kernels: BodyKernels) -> None:
    """Register the kernels of the body model whose handles are instances of ``handle_type`` (a NamedTuple class
    with a field ``P``, the packed parameters)."""
    if not (isinstance(handle_type, type) and issubclass(handle_type, tuple) and "P" in handle_type._fields):
        raise TypeError(f"handle_type: expected a NamedTuple class with a field 'P', got {handle_type!r}")
    if not isinstance(kernels, BodyKernels):
        raise TypeError(f"kernels: expected BodyKernels, got {type(kernels).__name__}")
    _REGISTRY[handle_type] = kernels


def body_kernels(handle: Any) -> BodyKernels:
    """The registered kernels of ``handle``'s body model (Python side)."""
    try:
        return _REGISTRY[type(handle)]
    except KeyError:
        raise TypeError(f"no body model registered for handles of type {type(handle).__name__}") from None


def _kernels_of(handle_type: types.Type) -> BodyKernels | None:
    if isinstance(handle_type, types.BaseNamedTuple):
        return _REGISTRY.get(handle_type.instance_class)
    return None


# ---- the stubs (callable from compiled code only) ------------------------------------------------------------------
def body_sizes(handle):  # pragma: no cover - replaced by the overload in compiled code
    """The :class:`BodySizes` of the handle's model (constants)."""
    raise NotImplementedError("body_sizes is callable from compiled code only")


def body_borrowed(handle):  # pragma: no cover
    """The same handle over a borrowed view of its parameters (:mod:`nms_gym._borrow`: no reference counting when
    it is passed on); the caller keeps the original alive while the view is used."""
    raise NotImplementedError("body_borrowed is callable from compiled code only")


def body_eval(handle, X, U, MM, has_M, AG, OUT, JD, want_jd, WS, BAD, nl, full):  # pragma: no cover
    """The model at lanes ``0 .. nl-1`` (vectorised); see the module docstring."""
    raise NotImplementedError("body_eval is callable from compiled code only")


def body_eval1(handle, X, U, MM, has_M, AG, OUT, JD, want_jd, WS, BAD, full):  # pragma: no cover
    """The model at lane 0 only (scalar code, bit-identical to :func:`body_eval`)."""
    raise NotImplementedError("body_eval1 is callable from compiled code only")


def body_ros2_stage(handle, stage, Y, F, K1, Y2, R, JD, h, nl, ny, ACC):  # pragma: no cover
    """One ROS2 stage (0: k1 and the stage-2 point; 1: k2 and the update, with finiteness sums in ACC)."""
    raise NotImplementedError("body_ros2_stage is callable from compiled code only")


# The overloads are compiled as calls, not inlined at the IR level: with numba 0.68, an ``inline="always"`` overload
# nested inside the ``inline="always"`` functions of the closed loop silently dropped the caller's earlier array
# writes (found by the loop's bit-identity checks). LLVM still inlines the small ones. They pass the flags through
# ``bool()`` and the lane count through ``int()``: a model's kernels are then compiled once whatever constants the
# callers pass (numba specialises a called function on literal arguments; nms_gym.body.kernels).
@overload(body_sizes)
def _ov_body_sizes(handle):
    k = _kernels_of(handle)
    if k is None:
        return None
    nx, nu, nout, o_force, njd, nwork = k.nx, k.nu, k.nout, k.o_force, k.njd, k.nwork

    def impl(handle):
        return BodySizes(nx, nu, nout, o_force, njd, nwork)

    return impl


@overload(body_borrowed)
def _ov_body_borrowed(handle):
    if _kernels_of(handle) is None:
        return None
    cls = handle.instance_class

    def impl(handle):
        return cls(borrow(handle.P))

    return impl


@overload(body_eval)
def _ov_body_eval(handle, X, U, MM, has_M, AG, OUT, JD, want_jd, WS, BAD, nl, full):
    k = _kernels_of(handle)
    if k is None:
        return None
    fn = k.eval_lanes

    def impl(handle, X, U, MM, has_M, AG, OUT, JD, want_jd, WS, BAD, nl, full):
        fn(X, U, MM, bool(has_M), AG, handle.P, OUT, JD, bool(want_jd), WS, BAD, int(nl), bool(full))

    return impl


@overload(body_eval1)
def _ov_body_eval1(handle, X, U, MM, has_M, AG, OUT, JD, want_jd, WS, BAD, full):
    k = _kernels_of(handle)
    if k is None:
        return None
    fn = k.eval_lane1

    def impl(handle, X, U, MM, has_M, AG, OUT, JD, want_jd, WS, BAD, full):
        fn(X, U, MM, bool(has_M), AG, handle.P, OUT, JD, bool(want_jd), WS, BAD, 1, bool(full))

    return impl


@overload(body_ros2_stage)
def _ov_body_ros2_stage(handle, stage, Y, F, K1, Y2, R, JD, h, nl, ny, ACC):
    k = _kernels_of(handle)
    if k is None:
        return None
    fn = k.ros2_stage

    def impl(handle, stage, Y, F, K1, Y2, R, JD, h, nl, ny, ACC):
        fn(stage, Y, F, K1, Y2, R, JD, handle.P, h, nl, ny, ACC)

    return impl
