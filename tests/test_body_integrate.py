"""simulate(): accuracy of the default fixed-step scheme (held trunk and free body in ground contact), one
implementation over lanes (a block of states equals single-state runs bit for bit), robustness, divergence
reporting, arguments."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest
from conftest import DATA

from nms_gym.body import Gait2de, Gait2deParams, SimulationDiverged, kernels, simulate
from nms_gym.body.excitations import alternating_hip_swing as alternating_swing
from nms_gym.body.excitations import piecewise_linear
from nms_gym.body.integrate import DEFAULT_DT
from nms_gym.body.params import S_CE_W
from nms_gym.body.physics import contact_friction_damping, contact_point_force

HELD = (0.0, 1.0, 0.0)
HELD_SWING_ERR_RAD = 0.0046  # max joint-angle error of the 3 s held swing at 1 ms vs 1/10 ms before ROS2-F (and now)
FREE_TOL_RAD = 0.01  # issue 14: max joint-angle deviation of free-body contact runs from converged RK4 at the default


@pytest.fixture(scope="module")
def held():
    return Gait2de(fixed_trunk=HELD)


def test_default_step_matches_ten_times_finer_reference(held):
    x0 = held.initial_state()
    t, X = simulate(held, x0, alternating_swing, 3.0)
    tr, Xr = simulate(held, x0, alternating_swing, 3.0, dt=DEFAULT_DT / 10)
    np.testing.assert_array_equal(t, tr)
    err = np.abs(X[:, 3:9] - Xr[:, 3:9]).max()
    assert err <= HELD_SWING_ERR_RAD, err  # (0.0045: the held trunk keeps the CE-only W, bit for bit)
    # the swing is a real one: the hip moves over more than 1 rad and the free knee follows
    assert np.ptp(X[:, 3]) > 1.0 and np.ptp(X[:, 4]) > 0.5
    # and the trunk is held
    assert np.all(X[:, 0:3] == HELD) and np.all(X[:, 9:12] == 0.0)


def test_rk4_at_its_accurate_step_agrees_with_ros2(held):
    x0 = held.initial_state()
    _, Xa = simulate(held, x0, alternating_swing, 1.0, dt=DEFAULT_DT / 10)
    _, Xb = simulate(held, x0, alternating_swing, 1.0, dt=0.25e-3, method="rk4")
    assert np.abs(Xa[:, 3:9] - Xb[:, 3:9]).max() < 2e-3


def test_random_excitations_ten_seconds_stay_finite():
    rng = np.random.default_rng(3)
    for model in (Gait2de(fixed_trunk=HELD), Gait2de()):
        table = rng.uniform(0, 1, (101, 16))  # a new random excitation every 0.1 s

        def exc(t, table=table):
            return table[min(int(t / 0.1), 100)]

        t, X = simulate(model, model.initial_state(), exc, 10.0, sample_dt=0.05)
        assert np.all(np.isfinite(X)) and t[-1] == 10.0 and X.shape == (201, 50)


def test_sampling_and_arguments(held):
    x0 = held.initial_state()
    t, X = simulate(held, x0, alternating_swing, 0.5, sample_dt=0.025)
    assert t[0] == 0.0 and t[-1] == 0.5 and len(t) == 21 and np.allclose(np.diff(t), 0.025)
    np.testing.assert_array_equal(X[0], x0)
    with pytest.raises(ValueError, match="t_end: must be a positive multiple of sample_dt"):
        simulate(held, x0, alternating_swing, 0.505, sample_dt=0.01)
    with pytest.raises(ValueError, match="x0: expected shape"):
        simulate(held, x0[:10], alternating_swing, 0.1)
    with pytest.raises(ValueError, match="excitation: expected the callable to return shape"):
        simulate(held, x0, lambda t: np.zeros(3), 0.1)
    with pytest.raises(ValueError, match="excitation: non-finite"):
        simulate(held, x0, lambda t: np.full(16, np.nan), 0.1)
    with pytest.raises(ValueError, match="method"):
        simulate(held, x0, alternating_swing, 0.1, method="euler")
    with pytest.raises(ValueError, match="dt"):
        simulate(held, x0, alternating_swing, 0.1, dt=-1.0)


def test_loads_drive_the_joints(held):
    x0 = held.initial_state()
    hip_moment = lambda t: np.array([0, 0, 0, 20.0, 0, 0, 0, 0, 0])  # noqa: E731  20 N m of R hip flexion
    _, X = simulate(held, x0, lambda t: np.zeros(16), 0.5, loads=hip_moment)
    _, X0 = simulate(held, x0, lambda t: np.zeros(16), 0.5)
    assert X[-1, 3] > X0[-1, 3] + 0.1


def test_divergence_is_reported_with_time_and_entries(held):
    """RK4 at 10 ms (40 x its stable step) under full excitation: the step drives CE lengths negative, then NaN; the
    error names the time and the entries, and is not mistaken for bad user input."""
    x0 = held.initial_state()
    with pytest.raises(SimulationDiverged, match=r"t = \d+\.\d+ s.*CE length <= 0.*Lce_R_Rectus") as info:
        simulate(held, x0, lambda t: np.full(16, 2.0), 1.0, dt=0.01, method="rk4")
    err = info.value
    assert np.all(np.isfinite(err.state)) and 0.0 <= err.time < 1.0 and "Lce_R_Rectus" in err.entries
    free = Gait2de()  # falling onto the ground with RK4 at 3 ms: the state explodes while still in the domain
    with pytest.raises(SimulationDiverged, match="fastest-changing entries") as info:
        simulate(free, free.initial_state(), lambda t: np.zeros(16), 1.0, dt=0.003, method="rk4")
    assert len(info.value.entries) == 5


def test_long_sample_interval_is_not_an_infinite_loop(held):
    """sample_dt spanning more integrator steps than one chunk (5000 steps of 1 ms) still advances."""
    t, X = simulate(held, held.initial_state(), alternating_swing, 10.0, sample_dt=5.0)
    assert t.tolist() == [0.0, 5.0, 10.0] and np.all(np.isfinite(X))


@pytest.fixture(scope="module")
def free_reference():
    """Converged RK4 (5 µs) runs of the free body in contact (``tests/data/make_replay_reference.py``)."""
    with np.load(DATA / "free_body_reference.npz") as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize(
    ("name", "t_judge", "ce_min_rad"),
    # measured at 1 ms, ROS2-F / CE-only W: replay 0.0032 / 0.087, stand_sway 0.0012 / 0.077, drop 0.0018 / 0.023
    [("replay", 0.3, 0.05), ("stand_sway", 1.0, 0.05), ("drop", 0.5, 0.015)],
)
def test_free_body_in_contact_matches_converged_reference_at_default_step(free_reference, name, t_judge,
                                                                          ce_min_rad):  # fmt: skip
    """The result21 walking solution replayed open loop from its first node (judged over the first 0.3 s), standing
    with swaying ankle and knee muscles, and a drop onto the feet: at the default 1 ms step every joint angle stays
    within 0.01 rad of RK4 at 5 µs. The same runs with the CE-only W (``method="ros2-ce"``, the scheme before
    ROS2-F) miss that bound (0.087 rad on the replay): the check can fail."""
    R = free_reference
    assert R[f"{name}_check_rad"] < 1e-6  # the reference agrees with RK4 at half its step
    sample_dt = float(R[f"{name}_t"][1])
    exc = piecewise_linear(R[f"{name}_ut"], R[f"{name}_u"])
    err = {}
    for method in ("ros2", "ros2-ce"):
        t, X = simulate(Gait2de(), R[f"{name}_x0"], exc, t_judge, sample_dt, method=method)
        q_ref = R[f"{name}_q"][: t.shape[0]]
        np.testing.assert_allclose(t, R[f"{name}_t"][: t.shape[0]], rtol=0, atol=1e-12)
        err[method] = np.abs(X[:, 3:9] - q_ref[:, 3:9]).max()
    assert err["ros2"] <= FREE_TOL_RAD, err
    assert err["ros2-ce"] > ce_min_rad > FREE_TOL_RAD, err
    if name == "replay":  # a walking step: the hip moves forward at about the solution's 1.1 m/s
        assert 0.25 < q_ref[-1, 0] - q_ref[0, 0] < 0.4


@pytest.mark.parametrize(("fixed_trunk", "ground_contact"), [(HELD, True), (None, False), (HELD, False)])
def test_ce_only_w_method_is_ros2_bit_for_bit_without_friction_in_w(walking_result21, fixed_trunk, ground_contact):
    """A held trunk or a body without ground has no friction in W: ``"ros2-ce"`` and ``"ros2"`` are the same."""
    model = Gait2de(fixed_trunk=fixed_trunk, ground_contact=ground_contact)
    _, data, _ = walking_result21
    exc = piecewise_linear(np.arange(400) * (0.642 / 400), data[:, 50:66])
    _, a = simulate(model, data[0, :50], exc, 0.2, 0.01)
    _, b = simulate(model, data[0, :50], exc, 0.2, 0.01, method="ros2-ce")
    np.testing.assert_array_equal(a, b)


def test_friction_in_w_only_for_a_free_body_with_ground():
    assert kernels.friction_in_w(Gait2de().packed)
    assert not kernels.friction_in_w(Gait2de(fixed_trunk=HELD).packed)
    assert not kernels.friction_in_w(Gait2de(ground_contact=False).packed)
    assert not kernels.friction_in_w(Gait2de(fixed_trunk=HELD, ground_contact=False).packed)
    ce = Gait2de().packed.copy()
    ce[S_CE_W] = 1.0  # what simulate(method="ros2-ce") passes
    assert not kernels.friction_in_w(ce)


@pytest.mark.parametrize("slip", [-4.0, -0.5, -1.9e-3, -1e-4, 0.0, 1.9e-3, 2e-3, 0.3, 1.0, 3.0])
def test_friction_damping_is_the_secant_of_the_friction_force(slip):
    """d = −F_x/ẋ at slip speeds ẋ = slip·v0 (the damping ROS2-F puts in W): the secant of the friction force,
    equal to its slope −∂F_x/∂ẋ = μ F_y/(2 v0) at ẋ = 0 (also on the series branch near 0), above the slope
    elsewhere; clipped at 0 off the ground."""
    c = Gait2deParams.default().contact
    args = (c.stiffness, c.damping, c.linear_term, c.friction, c.v0)
    y, vx, vy, dv = -0.01, slip * c.v0, -0.05, 1e-5 * c.v0
    fx, fy = contact_point_force(y, vx, vy, *args)
    d = contact_friction_damping(y, vx, vy, *args)
    slope = -(contact_point_force(y, vx + dv, vy, *args)[0] - contact_point_force(y, vx - dv, vy, *args)[0]) / (2 * dv)
    assert fy > 0.0 and d > 0.0
    z = vx / (2 * c.v0)
    ratio = 1.0 if z == 0.0 else math.tanh(z) / z  # the secant's shape, tanh(z)/z (its series branch: |z| < 1e-3)
    assert d == pytest.approx(c.friction * fy / (2 * c.v0) * ratio, rel=1e-12)
    if slip == 0.0:
        assert d == pytest.approx(slope, rel=1e-6)
    else:
        assert d == pytest.approx(-fx / vx, rel=1e-9)
        assert d >= slope * (1 - 1e-6)
    if abs(slip) >= 3.0:  # sliding (|ẋ| = 3 v0: tanh(1.5) = 0.91 of μ F_y): the slope is below a third of the secant
        assert slope < d / 3
    assert contact_friction_damping(0.01, vx, vy, *args) == 0.0  # in the air F_y < 0 (the 1 N/m term): clipped


@nb.njit(cache=True, error_model="numpy")
def _ros2_block(X, UT, P, h, nsteps):
    """``nsteps`` ROS2 steps of the states in the columns of X (50, n), all under the excitations UT (nsteps + 1,
    16) at the step boundaries, as one block: the vector model (eval_lanes, with the argument types of the
    package's own calls) and the package's ROS2 stage."""
    n = X.shape[1]
    gain = np.ones(n)
    off, on = bool(False), bool(True)  # noqa: UP018 (not literals: the package's one compiled eval_lanes)
    out = np.empty((kernels.NOUT, n))
    jd = np.empty((kernels.NJD, n))
    k1 = np.zeros((50, n))
    y2 = np.zeros((50, n))
    r = np.zeros((50, n))
    ub = np.empty((16, n))
    mb = np.zeros((9, n))
    ws = np.empty((kernels.NWORK, n))
    bad = np.empty(n)
    acc = np.zeros((4, n))
    for s in range(nsteps):
        for stage in range(2):
            for i in range(16):
                for b in range(n):
                    ub[i, b] = UT[s + stage, i]
            kernels.eval_lanes(X if stage == 0 else y2, ub, mb, off, gain, P, out, jd, bool(stage == 0), ws, bad,
                               int(n), on)
            kernels.ros2_stage_lanes(stage, X, out, k1, y2, r, jd, P, h, n, 50, acc)


@pytest.mark.parametrize("fixed_trunk", [None, HELD])
def test_a_block_of_states_equals_single_state_runs_bit_for_bit(walking_result21, fixed_trunk):
    """37 states of the walking solution (every 10th node: feet in and out of contact) advanced 100 ROS2 steps as
    one vectorised block equal 37 single-state ``simulate`` runs (scalar code) bit for bit, free and held."""
    model = Gait2de(fixed_trunk=fixed_trunk)
    _, data, _ = walking_result21
    x0 = data[::10, :50].copy()
    if fixed_trunk is not None:
        x0[:, 0:3], x0[:, 9:12] = fixed_trunk, 0.0
    exc = piecewise_linear(np.arange(400) * (0.642 / 400), data[:, 50:66])
    h, nsteps = DEFAULT_DT, 100
    UT = np.array([exc(i * h) for i in range(nsteps + 1)])
    X = np.ascontiguousarray(x0.T)
    _ros2_block(X, UT, model.packed, h, nsteps)
    for b in range(x0.shape[0]):
        _, Xs = simulate(model, x0[b], exc, nsteps * h, sample_dt=nsteps * h, dt=h)
        np.testing.assert_array_equal(X[:, b], Xs[-1])
