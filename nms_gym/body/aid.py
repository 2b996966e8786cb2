r"""The equilibrium aid: an external physical model that steadies gait2de's trunk, scaled by one level ``aid``.

The seed paper's walking step uses "an equilibrium aid". Here it is a documented body-side model, not a change to the
body: generalised forces on the three trunk coordinates q = (x, y, θ) (hip x, hip y in m, trunk angle in rad,
:mod:`nms_gym.body.layout`), i.e. a force (F_x, F_y) at the **hip point** and a moment M_θ on the trunk::

    M_θ = aid · [ −k_θ (θ − θ_ref) − c_θ θ̇ ]                               trunk-pitch stabiliser (N m)
    F_y = aid · max(0, f_bw m g + k_y (y_ref − y) − c_y ẏ)                  body-weight support (N, upward only)
    F_x = aid · c_x (v_ref − ẋ)                                             horizontal guidance (N)

with the parameters of :class:`AidParams` (``nms_gym/body/aid.toml``, units and reasoning there), m g the body's
weight from its own segment masses (735.8 N for the default 75 kg body) and ``aid`` ∈ [0, 1] the level: every term
is proportional to it, and ``aid = 0`` is the body without aid bit for bit (the kernels skip the aid). The vertical
support is a harness: it can only pull up. Its constant part f_bw m g is limited to f_bw ≤ 1, so it cannot lift a
body at rest (a constant force above body weight would launch it); the spring-damper part k_y, c_y only acts below
(or while falling towards) y_ref, catching a collapsing body like a harness cable with some stretch.

Because the force acts at the hip and q₀, q₁ are the hip's coordinates, these are the generalised forces
Q_aid = (F_x, F_y, M_θ, 0, …, 0) directly, and the power the aid delivers to the body is

    P_aid = Q_aid · q̇ = F_x ẋ + F_y ẏ + M_θ θ̇   (W),   its work  W_aid = ∫ P_aid dt   (J).

The stiffness terms are conservative (no net work over a closed cycle, while the harness stays taut); the damping
terms only remove energy; the preload f_bw m g does work m g f_bw Δy. "Less aid" is measurable as a smaller level
and as less work |W_aid| or positive work ∫ max(P_aid, 0) dt per stride (:func:`aid_work`).

Implementation: :func:`aid_trunk_loads` is the one scalar numba function of these equations; the compiled body
(:mod:`nms_gym.body.kernels`, for :class:`~nms_gym.body.Gait2de` built with ``aid=``) inlines it into its
generalised forces, so :func:`~nms_gym.body.simulate` and the closed loop (:class:`~nms_gym.loop.ClosedLoop`,
``aid=``) get the aid with no change to their compiled code, and :func:`aid_loads` evaluates it over a leading
batch axis from Python. The aid acts on a free trunk only (a held trunk's trunk rows are not solved).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numba as nb
import numpy as np

from .._config import ConfigError, TomlParams
from . import layout
from .params import Gait2deParams

__all__ = ["NAID", "AidParams", "AidWork", "aid_loads", "aid_power", "aid_trunk_loads", "aid_work", "pack_aid"]

# the packed aid block (NAID floats; in the body's packed parameters at params.S_AID)
A_LEVEL, A_KTH, A_CTH, A_THREF, A_FBW, A_KY, A_CY, A_YREF, A_CX, A_VREF = range(10)
NAID = 10


@dataclass(frozen=True)
class AidParams(TomlParams):
    """The equilibrium aid's parameters (module docstring for the equations; units and reasons in ``aid.toml``).

    ``AidParams.default()`` is the packaged full aid (level 1: pitch stabiliser and harness spring, no constant
    support, no guidance); ``p.at(0.3)`` the same aid at level 0.3. Bad values raise :class:`ConfigError` (a
    ``ValueError``) naming the field.
    """

    _toml = ("nms_gym.body", "aid.toml")

    aid: float  # -, level in [0, 1]
    pitch_stiffness: float  # N m/rad
    pitch_damping: float  # N m s/rad
    pitch_ref: float  # rad
    bw_fraction: float  # -, of body weight, in [0, 1]
    height_stiffness: float  # N/m
    height_damping: float  # N s/m
    height_ref: float  # m, hip height
    guide_damping: float  # N s/m
    guide_speed: float  # m/s

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ConfigError(f"AidParams.{f.name}: expected a number, got {v!r}")
            if not math.isfinite(v):
                raise ConfigError(f"AidParams.{f.name}: must be finite, got {v!r}")
        for name in ("aid", "bw_fraction"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"AidParams.{name}: must lie in [0, 1], got {v!r}")
        for name in ("pitch_stiffness", "pitch_damping", "height_stiffness", "height_damping", "guide_damping"):
            v = getattr(self, name)
            if v < 0.0:
                raise ConfigError(f"AidParams.{name}: must be >= 0, got {v!r}")


    def at(self, level: float) -> AidParams:
        """The same aid at another level (in [0, 1])."""
        return self.replace(aid=level)


def pack_aid(aid: AidParams, body: Gait2deParams | None = None) -> np.ndarray:
    """The (NAID,) float64 block the compiled aid reads (the constant support as a force: f_bw m g in N, m g from
    ``body``'s masses, default the original 75 kg body)."""
    if not isinstance(aid, AidParams):
        raise TypeError(f"aid: expected AidParams, got {type(aid).__name__}")
    body = Gait2deParams.default() if body is None else body
    v = np.zeros(NAID)
    v[A_LEVEL] = aid.aid
    v[A_KTH], v[A_CTH], v[A_THREF] = aid.pitch_stiffness, aid.pitch_damping, aid.pitch_ref
    v[A_FBW] = aid.bw_fraction * body.body_weight
    v[A_KY], v[A_CY], v[A_YREF] = aid.height_stiffness, aid.height_damping, aid.height_ref
    v[A_CX], v[A_VREF] = aid.guide_damping, aid.guide_speed
    return v


# ---- the equations (one scalar function, inlined into the body kernels and the batched evaluation below) ---------
@nb.njit(cache=True, error_model="numpy", inline="always")
def aid_trunk_loads(y: float, th: float, vx: float, vy: float, vth: float, A, a0: int) -> tuple[float, float, float]:
    """(F_x, F_y, M_θ): the aid's generalised forces on hip x (N), hip y (N) and the trunk angle (N m) at hip height
    ``y`` (m), trunk angle ``th`` (rad) and their speeds ``vx``, ``vy`` (m/s), ``vth`` (rad/s), from the packed aid
    block ``A[a0 : a0 + NAID]`` (:func:`pack_aid`). Equations: module docstring."""
    level = A[a0 + A_LEVEL]
    mz = level * (-A[a0 + A_KTH] * (th - A[a0 + A_THREF]) - A[a0 + A_CTH] * vth)
    lift = A[a0 + A_FBW] + A[a0 + A_KY] * (A[a0 + A_YREF] - y) - A[a0 + A_CY] * vy
    fy = level * (lift if lift > 0.0 else 0.0)
    fx = level * (A[a0 + A_CX] * (A[a0 + A_VREF] - vx))
    return fx, fy, mz


@nb.njit(cache=True, error_model="numpy")
def _aid_batch(X, A, out):
    for i in range(X.shape[0]):
        fx, fy, mz = aid_trunk_loads(X[i, 1], X[i, 2], X[i, 9], X[i, 10], X[i, 11], A, 0)
        out[i, 0] = fx
        out[i, 1] = fy
        out[i, 2] = mz


def _states(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim < 1 or x.shape[-1] != layout.NSTATES:
        raise ValueError(f"x: expected shape (..., {layout.NSTATES}), got {x.shape}")
    if not np.all(np.isfinite(x[..., : 2 * layout.NDOF])):
        raise ValueError("x: non-finite values in q or qdot")
    return x


def aid_loads(x: np.ndarray, aid: AidParams, body: Gait2deParams | None = None) -> np.ndarray:
    """The aid's generalised forces Q_aid (..., 9) at states ``x`` (..., 50): (F_x, F_y, M_θ) in the trunk rows
    (N, N, N m; a force at the hip point and a moment on the trunk), zeros in the six joint rows.

    These are generalised forces (what the body adds for ``Gait2de(aid=...)``), not the ``M`` argument of
    :meth:`~nms_gym.body.Gait2de.dynamics`, whose forces act at the trunk CM."""
    x = _states(x)
    A = pack_aid(aid, body)
    lead = x.shape[:-1]
    X = np.ascontiguousarray(x.reshape(-1, layout.NSTATES))
    out = np.zeros((X.shape[0], layout.NDOF))
    _aid_batch(X, A, out)
    return out.reshape(*lead, layout.NDOF)


def aid_power(x: np.ndarray, aid: AidParams, body: Gait2deParams | None = None) -> np.ndarray:
    """P_aid = Q_aid · q̇ (W) at states ``x`` (..., 50): the power the aid delivers to the body."""
    x = _states(x)
    q = aid_loads(x, aid, body)
    return np.einsum("...j,...j->...", q[..., layout.TRUNK_Q], x[..., layout.TRUNK_QDOT])


class AidWork(NamedTuple):
    """The aid's mechanical work over a recording (:func:`aid_work`).

    Attributes:
        work: ∫ P_aid dt over the whole recording (J; negative = the aid took energy out, e.g. its dampers).
        positive_work: ∫ max(P_aid, 0) dt (J): the energy the aid put in.
        stride_work: (n_strides,) ∫ P_aid dt between consecutive heel strikes (J); empty without heel strikes.
        stride_positive_work: (n_strides,) the same for max(P_aid, 0).
        power: (K,) P_aid at the samples (W).
    """

    work: float
    positive_work: float
    stride_work: np.ndarray
    stride_positive_work: np.ndarray
    power: np.ndarray


def aid_work(t: np.ndarray, X: np.ndarray, aid: AidParams, body: Gait2deParams | None = None,
             heel_strikes: np.ndarray | None = None) -> AidWork:  # fmt: skip
    """The aid's work over a recording ``t`` (K,) s, ``X`` (K, 50) (e.g. :func:`~nms_gym.body.simulate`'s output):
    the trapezoidal integral of P_aid over the samples (so its accuracy is that of the sampling), in total, of its
    positive part, and per stride between consecutive ``heel_strikes`` times (s; e.g. one foot's heel strikes from
    :func:`nms_gym.gait.detect_events`), the cumulative integrals interpolated linearly at the strike times."""
    t = np.asarray(t, dtype=np.float64)
    X = np.asarray(X, dtype=np.float64)
    if t.ndim != 1 or t.shape[0] < 2:
        raise ValueError(f"t: expected a 1-D array of at least 2 times, got shape {t.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)):
        raise ValueError("t: times must be finite and strictly increasing")
    if X.shape != (t.shape[0], layout.NSTATES):
        raise ValueError(f"X: expected shape ({t.shape[0]}, {layout.NSTATES}), got {X.shape}")
    p = aid_power(X, aid, body)
    dt = np.diff(t)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * dt)])
    pp = np.maximum(p, 0.0)
    cum_pos = np.concatenate([[0.0], np.cumsum(0.5 * (pp[1:] + pp[:-1]) * dt)])
    if heel_strikes is None:
        sw = swp = np.zeros(0)
    else:
        hs = np.asarray(heel_strikes, dtype=np.float64)
        if hs.ndim != 1 or not np.all(np.isfinite(hs)) or np.any(np.diff(hs) <= 0):
            raise ValueError("heel_strikes: expected a 1-D array of strictly increasing finite times (s)")
        if hs.size and (hs[0] < t[0] or hs[-1] > t[-1]):
            raise ValueError(f"heel_strikes: times must lie within the recording [{t[0]:g}, {t[-1]:g}] s")
        sw = np.diff(np.interp(hs, t, cum))
        swp = np.diff(np.interp(hs, t, cum_pos))
    return AidWork(float(cum[-1]), float(cum_pos[-1]), sw, swp, p)
