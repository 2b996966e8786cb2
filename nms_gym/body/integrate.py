r"""Fixed-step integration of gait2de.

**Scheme (default ``method="ros2"``).** gait2de is stiff: at low activation a taut muscle's CE length relaxes
with time constants near 30 µs, so explicit RK4 needs small steps (on the swing below: 0.25 ms for 0.01 rad;
0.5 ms gives 0.40 rad and 1 ms diverges). We use the two-stage linearly implicit Rosenbrock method ROS2
(Verwer, Spee, Blom & Hundsdorfer 1999, SIAM J. Sci. Comput. 20:1456) with ``W = I - γ h J_W``, γ = 1 + 1/√2,
where ``J_W`` holds each muscle's own analytic derivatives in the 16 CE-length rows: the stabilising part of
∂(dLce/dt)/∂Lce, and ∂(dLce/dt)/∂Lm · dLm/dq, the path-length coupling that lets the fast CE mode follow the
moving joints (without it the swing below is 0.22 rad off at 1 ms). ROS2 is second order for *any* W, so the CE
lengths are treated implicitly (L-stable for their fast modes) while the multibody, activation (and, in the closed
loop, neural) states stay explicit. W is block-triangular: two model evaluations and a division per muscle per
step, no Newton iteration. The excitations are evaluated at both ends of the step (``u(t_n)`` in stage 1,
``u(t_n + h)`` in stage 2). The stage is :func:`nms_gym.body.kernels.ros2_stage_lanes`, one implementation over a
block of states that the body alone and the closed loop (:mod:`nms_gym.loop`) share; a block gives every state
bit for bit what a single-state run gives.

**Free body in ground contact ("ROS2-F").** With a free trunk and ground contact, ``J_W`` also holds the ground friction
in the speed rows, as a damper: −M⁻¹ D_f with D_f = Σ_p d_p j_pᵀ j_p over the 10 contact points p, j_p the ground-x row
of the point's Jacobian and d_p = max(0, μ F_y,p tanh(z_p)/(2 v0 z_p)), z_p = ẋ_p/(2 v0), the friction's secant damping
−F_x/ẋ (:func:`nms_gym.body.physics.contact_friction_damping`; it equals the slope −∂F_x/∂ẋ where a point sticks and
stays non-zero where it slides, so a point decelerating back into stick within a step stays implicit). The speed rows
of W k = r are A k_v = M r_v with A = M(y_n) + γh D_f(y_n), symmetric positive definite, solved as
k_v = r_v − A⁻¹(γh D_f r_v): per step one more 9 × 9 Cholesky (frozen for the step) and, per stage, a matrix-vector
product and a triangular-solve pair. Nothing else enters W. A held trunk or a body without ground
(:func:`nms_gym.body.kernels.friction_in_w`) keeps the CE-only W, bit for bit and at the same cost; ``method="ros2-ce"``
gives the CE-only W to a free body in contact too (for comparisons). ROS2 is second order with any W.

**Contract.** At the default step ``DEFAULT_DT`` = 1 ms every joint angle stays within 0.01 rad of a converged
reference on the runs of ``tests/test_body_integrate.py`` and ``tests/data/free_body_reference.npz`` (the result21
replay, standing, a drop, the walker; the trunk-held swing), which pin the figures. ``method="rk4"`` (classical
Runge–Kutta) is available for comparison, with the 0.25 ms step it needs (``RK4_DT``) as its default. The measured
accuracy and cost of every scheme tried, and why this one was chosen, are in ``nms_gym/studies/README.md``
("The integrator").
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .._limits import check_recording
from . import kernels as K
from . import layout
from .model import Gait2de, _real
from .params import S_CE_W

DEFAULT_DT = 1e-3  # s, ROS2 step (max joint-angle error: 0.0046 rad on the 3 s held hip swing, 2 ms gives 0.019;
# free body, result21 replay over 0.3 s: 0.0032 rad, 2 ms gives 0.012; the CPG walker 0.0039; module docstring)
RK4_DT = 0.25e-3  # s, the RK4 step that keeps the swing within 0.01 rad
# "ros2-ce": ROS2 with the CE-only W for a free body in contact too (the scheme before ROS2-F), for comparisons
METHODS = {"ros2": K.METHOD_ROS2, "ros2-ce": K.METHOD_ROS2, "rk4": K.METHOD_RK4}
_CHUNK_STEPS = 4096


def _culprit_names(model: Gait2de, x: np.ndarray, u: np.ndarray, m: np.ndarray | None) -> list[str]:
    """The entries of the last finite state to blame: those outside the model's domain (CE lengths <= 0, which the
    failed step produced), else the five fastest-changing ones."""
    lce = x[layout.LCE]
    out_of_domain = [layout.STATE_NAMES[layout.LCE.start + i] for i in np.flatnonzero(~(lce > 0.0))]
    if out_of_domain:
        return out_of_domain[:5]
    rates = np.abs(model.dynamics(x, u, m).xdot)
    return [layout.STATE_NAMES[i] for i in np.argsort(rates)[::-1][:5]]


def _culprits(model: Gait2de, x: np.ndarray, u: np.ndarray, m: np.ndarray | None) -> str:
    names = _culprit_names(model, x, u, m)
    if not np.all(x[layout.LCE] > 0.0):
        return f"the last finite state had already left the model's domain (CE length <= 0): {names}"
    return f"fastest-changing entries of the last finite state: {names}"


class SimulationDiverged(RuntimeError):
    """The state became non-finite. ``time`` (s) is the start of the failed step; ``state`` the last finite state."""

    def __init__(self, message: str, time: float, state: np.ndarray, entries: list[str]):
        super().__init__(message)
        self.time = time
        self.state = state
        self.entries = entries


def simulate(
    model: Gait2de,
    x0: np.ndarray,
    excitation: Callable[[float], np.ndarray],
    t_end: float,
    sample_dt: float = 0.01,
    *,
    dt: float | None = None,
    method: str = "ros2",
    loads: Callable[[float], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Simulate ``model`` from ``x0`` under ``excitation(t) -> (16,)`` for ``t_end`` seconds.

    Args:
        model: the body (free or with a held trunk).
        x0: initial state (50,).
        excitation: callable of time (s) returning the 16 excitations, in [0, 2] (the model's validated domain,
            ``nms_gym.body.kernels.U_MIN``/``U_MAX``).
        t_end: duration (s); a positive multiple of ``sample_dt``.
        sample_dt: output sampling interval (s).
        dt: integrator step (s); default ``DEFAULT_DT`` for ROS2, ``RK4_DT`` for RK4. It is reduced so that it
            divides ``sample_dt`` exactly.
        method: ``"ros2"`` (default, stiff-aware; ROS2-F for a free body in contact), ``"rk4"``, or
            ``"ros2-ce"``: ROS2 with the CE-only W also for a free body in contact (the scheme before ROS2-F, for
            comparisons; the same as ``"ros2"`` for a held trunk or without ground).
        loads: optional callable of time returning the 9 external loads M.

    Returns:
        ``t`` (K,) with t[0] = 0 and t[-1] = t_end, and ``X`` (K, 50), the states at those times.

    Raises:
        ValueError: bad arguments (naming the argument).
        SimulationDiverged: the state became non-finite; the message gives the time and offending entries.
    """
    if not isinstance(model, Gait2de):
        raise TypeError(f"model: expected Gait2de, got {type(model).__name__}")
    if method not in METHODS:
        raise ValueError(f"method: expected one of {sorted(METHODS)}, got {method!r}")
    x = _real("x0", x0).copy()
    if x.shape != (layout.NSTATES,):
        raise ValueError(f"x0: expected shape (50,), got {x.shape}")
    if not np.all(np.isfinite(x)):
        bad = [layout.STATE_NAMES[i] for i in np.flatnonzero(~np.isfinite(x))]
        raise ValueError(f"x0: non-finite values in entries {bad}")
    if np.any(x[layout.LCE] <= 0.0):
        bad = [layout.STATE_NAMES[layout.LCE.start + i] for i in np.flatnonzero(x[layout.LCE] <= 0.0)]
        raise ValueError(f"x0: CE lengths (Lce/Lceopt) must be positive, got non-positive entries {bad}")
    for name, val in (("t_end", t_end), ("sample_dt", sample_dt)):
        if isinstance(val, bool) or not (isinstance(val, int | float | np.floating | np.integer) and np.isfinite(val)
                                         and val > 0):  # fmt: skip
            raise ValueError(f"{name}: expected a positive finite number of seconds, got {val!r}")
    nsamp = round(t_end / sample_dt)
    if nsamp < 1 or abs(nsamp * sample_dt - t_end) > 1e-9 * max(1.0, t_end):
        raise ValueError(f"t_end: must be a positive multiple of sample_dt={sample_dt} s, got {t_end}")
    check_recording("simulate", f"t_end = {t_end:g} s at sample_dt = {sample_dt:g} s", nsamp + 1,
                    8 * (layout.NSTATES + 1), "shorten t_end or raise sample_dt")
    if dt is None:
        dt = RK4_DT if method == "rk4" else DEFAULT_DT
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: expected a positive finite step in seconds, got {dt!r}")
    nsub = max(1, int(np.ceil(sample_dt / dt - 1e-9)))
    h = sample_dt / nsub
    if model.fixed_trunk is not None:
        x[layout.TRUNK_Q] = model.fixed_trunk
        x[layout.TRUNK_QDOT] = 0.0
    mcode = METHODS[method]
    packed = model.packed
    if method == "ros2-ce":
        packed = packed.copy()
        packed[S_CE_W] = 1.0
        packed.setflags(write=False)  # (the same compiled specialisation as model.packed)
    per_step = 1 if mcode == K.METHOD_ROS2 else 2  # input samples per step

    XS = np.empty((nsamp + 1, layout.NSTATES))
    XS[0] = x
    total = nsamp * nsub
    done = 0
    has_m = loads is not None
    while done < total:
        n = min(max(1, _CHUNK_STEPS // nsub) * nsub, total - done)  # whole samples per chunk
        times = (done + np.arange(n * per_step + 1) / per_step) * h
        UT = _tabulate("excitation", excitation, times, layout.NMUS, (K.U_MIN, K.U_MAX))
        MT = _tabulate("loads", loads, times, layout.NDOF) if has_m else np.zeros((1, layout.NDOF))
        bad = K.simulate_body(x, UT, MT, has_m, packed, h, n, nsub, mcode, XS, done // nsub)
        if bad >= 0:
            t_fail = (done + bad) * h
            raise SimulationDiverged(
                f"simulate: state became non-finite in the step starting at t = {t_fail:.6f} s (dt = {h:g} s, "
                f"method {method}); {_culprits(model, x, UT[bad * per_step], MT[bad * per_step] if has_m else None)}",
                t_fail,
                x.copy(),
                _culprit_names(model, x, UT[bad * per_step], MT[bad * per_step] if has_m else None),
            )
        done += n
    t = np.arange(nsamp + 1) * sample_dt
    t[-1] = t_end
    return t, XS


def _tabulate(name: str, fn: Callable[[float], np.ndarray], times: np.ndarray, width: int,
              bounds: tuple[float, float] | None = None) -> np.ndarray:  # fmt: skip
    table = np.empty((times.shape[0], width))
    for i, t in enumerate(times):
        row = np.asarray(fn(float(t)), dtype=np.float64)
        if row.shape != (width,):
            raise ValueError(f"{name}: expected the callable to return shape ({width},), got {row.shape} at t = {t}")
        table[i] = row
    if not np.all(np.isfinite(table)):
        i = int(np.flatnonzero(~np.all(np.isfinite(table), axis=1))[0])
        raise ValueError(f"{name}: non-finite value returned at t = {times[i]}")
    if bounds is not None and (table.min() < bounds[0] or table.max() > bounds[1]):
        i = int(np.flatnonzero(np.any((table < bounds[0]) | (table > bounds[1]), axis=1))[0])
        raise ValueError(f"{name}: values must lie in [{bounds[0]:g}, {bounds[1]:g}], got {table[i].tolist()} at "
                         f"t = {times[i]}")  # fmt: skip
    return table
