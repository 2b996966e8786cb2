"""The equilibrium aid (nms_gym.body.aid): its loads, its work, its effect on a passive free body, its input checks."""

from __future__ import annotations

import math
from importlib import resources

import numpy as np
import pytest

from nms_gym._config import ConfigError
from nms_gym.body import AidParams, Gait2de, Gait2deParams, aid_loads, aid_power, aid_work, layout, simulate
from nms_gym.body.aid import pack_aid
from nms_gym.body.params import S_AID

ZERO = np.zeros(layout.NMUS)
T_STAND = 2.0  # s


def _passive(model: Gait2de, t_end: float = T_STAND) -> tuple[np.ndarray, np.ndarray]:
    """The passive free body (zero excitations, ground contact on) from the model's standing initial state."""
    return simulate(model, model.initial_state(), lambda t: ZERO, t_end, 0.01)


@pytest.fixture(scope="module")
def unaided():
    return _passive(Gait2de())


def _random_states(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = Gait2de().initial_state()
    X = np.repeat(x[None], n, axis=0)
    X[:, layout.Q] += rng.normal(0.0, 0.1, (n, layout.NDOF))
    X[:, layout.QDOT] += rng.normal(0.0, 0.5, (n, layout.NDOF))
    return X


# ---- the passive body: aid = 1 holds it, aid = 0 lets it fall ------------------------------------------------------
def test_passive_body_falls_without_aid(unaided):
    _, X = unaided
    # measured: the hip drops to -0.05 m (the trunk lies on the floor), the trunk pitches to 2.27 rad
    assert X[:, 1].min() < 0.6
    assert np.abs(X[:, 2]).max() > 0.7


def test_full_aid_holds_the_passive_body_up():
    aid = AidParams.default()
    t, X = _passive(Gait2de(aid=aid))
    # measured: hip height >= 0.808 m (the harness spring carries the weight), |trunk angle| <= 0.011 rad
    assert X[:, 1].min() > 0.75
    assert np.abs(X[:, 2]).max() < 0.05
    w = aid_work(t, X, aid)
    # measured: -76.8 J in all, +13.0 J of it positive (the damping and the harness absorb the settling)
    assert w.work == pytest.approx(-76.8, abs=2.0)
    assert w.positive_work == pytest.approx(13.0, abs=1.0)


def test_full_body_weight_support_holds_the_body_but_lets_it_float():
    """A constant 100 % body-weight support holds the passive body up, but does not pin it: the feet unload, the
    contact's stored compression pushes the body up and nothing stops it (measured: the hip rises 5.7 cm in 2 s).
    This is why the packaged aid supports the weight with a harness spring instead."""
    aid = AidParams.default().replace(bw_fraction=1.0, height_stiffness=0.0, height_damping=0.0)
    t, X = _passive(Gait2de(aid=aid))
    assert X[:, 1].min() > X[0, 1] - 0.01
    assert np.abs(X[:, 2]).max() < 0.05
    assert 0.02 < X[-1, 1] - X[0, 1] < 0.15
    w = aid_work(t, X, aid)
    mg = 75.0 * 9.81
    assert w.work == pytest.approx(mg * (X[-1, 1] - X[0, 1]), rel=1e-3)  # a constant force: F Δy


def test_aid_level_zero_is_the_body_without_aid_bit_for_bit(unaided):
    _, X = unaided
    _, X0 = _passive(Gait2de(aid=AidParams.default().at(0.0)))
    np.testing.assert_array_equal(X0, X)
    x = _random_states(5)
    u = np.full((5, layout.NMUS), 0.1)
    a = Gait2de(aid=AidParams.default().at(0.0)).dynamics(x, u)
    b = Gait2de().dynamics(x, u)
    np.testing.assert_array_equal(a.xdot, b.xdot)


def test_intermediate_aid_is_between(unaided):
    """Half the aid: the hip sinks lower than with the full aid but stays far above the unaided fall (measured over
    2 s: lowest hip 0.648 m vs 0.808 m aided and -0.05 m unaided; largest pitch 0.036 vs 0.011 and 2.27 rad)."""
    _, X = _passive(Gait2de(aid=AidParams.default().at(0.5)))
    _, X1 = _passive(Gait2de(aid=AidParams.default()))
    _, X0 = unaided
    assert X0[:, 1].min() + 0.3 < X[:, 1].min() < X1[:, 1].min() - 0.05
    assert np.abs(X1[:, 2]).max() < np.abs(X[:, 2]).max() < 0.2 < np.abs(X0[:, 2]).max()


# ---- the loads ----------------------------------------------------------------------------------------------------
def test_loads_scale_linearly_with_the_level():
    X = _random_states(50, seed=1)
    full = AidParams.default().replace(bw_fraction=0.4, guide_damping=80.0)
    q1 = aid_loads(X, full)
    assert q1.shape == (50, layout.NDOF)
    assert np.all(q1[:, 3:] == 0.0)
    assert np.abs(q1[:, :3]).max() > 10.0
    for level in (0.0, 0.25, 0.7):
        np.testing.assert_allclose(aid_loads(X, full.at(level)), level * q1, rtol=1e-13, atol=1e-12)
    assert np.all(aid_loads(X, full.at(0.0)) == 0.0)


def test_loads_follow_the_documented_equations():
    aid = AidParams.default().replace(bw_fraction=0.3, guide_damping=50.0)
    x = Gait2de().initial_state()
    x[1], x[2], x[9], x[10], x[11] = 0.90, 0.1, 0.5, -0.2, 0.3
    fx, fy, mz = aid_loads(x, aid)[:3]
    mg = 75.0 * 9.81
    assert mz == pytest.approx(-1000.0 * 0.1 - 180.0 * 0.3, rel=1e-12)
    assert fy == pytest.approx(0.3 * mg + 5000.0 * (0.95 - 0.90) + 500.0 * 0.2, rel=1e-12)
    assert fx == pytest.approx(50.0 * (1.1 - 0.5), rel=1e-12)
    x[1], x[10] = 1.2, 1.0  # far above the reference height, rising: the harness goes slack, never pushes down
    assert aid_loads(x, aid)[1] == 0.0
    assert aid_power(x, aid) == pytest.approx(fx * 0.5 + mz * 0.3, rel=1e-12)


def test_compiled_aid_matches_the_python_loads():
    """Gait2de(aid=...) adds Q_aid to the generalised forces: the same as the loads M that give those generalised
    forces (M's forces act at the trunk CM, so the trunk moment gets their moment about the hip taken out)."""
    aid = AidParams.default().replace(bw_fraction=0.5, guide_damping=60.0)
    X = _random_states(8, seed=2)
    U = np.full((8, layout.NMUS), 0.05)
    Q = aid_loads(X, aid)
    trunk = Gait2deParams.default().segments.trunk
    a, b = trunk.cm_x, trunk.cm_y
    th = X[:, 2]
    M = np.zeros_like(Q)
    M[:, 0], M[:, 1] = Q[:, 0], Q[:, 1]
    dxdth = -a * np.sin(th) - b * np.cos(th)  # d(trunk CM)/d(theta)
    dydth = a * np.cos(th) - b * np.sin(th)
    M[:, 2] = Q[:, 2] - (Q[:, 0] * dxdth + Q[:, 1] * dydth)
    got = Gait2de(aid=aid).dynamics(X, U).xdot
    want = Gait2de().dynamics(X, U, M).xdot
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-8)
    assert np.abs(got - Gait2de().dynamics(X, U).xdot).max() > 1.0  # the aid does change the accelerations


def test_aid_does_not_act_on_a_held_trunk():
    held = (0.0, 1.0, 0.0)
    x = Gait2de(fixed_trunk=held).initial_state()
    a = Gait2de(fixed_trunk=held, aid=AidParams.default()).dynamics(x, ZERO + 0.1)
    b = Gait2de(fixed_trunk=held).dynamics(x, ZERO + 0.1)
    np.testing.assert_array_equal(a.xdot, b.xdot)


# ---- work -----------------------------------------------------------------------------------------------------------
def _cycle(amplitude: float = 0.2, period: float = 1.0, n: int = 401):
    t = np.linspace(0.0, period, n)
    X = np.repeat(Gait2de().initial_state()[None], n, axis=0)
    w = 2.0 * math.pi / period
    X[:, 2] = amplitude * np.sin(w * t)
    X[:, 11] = amplitude * w * np.cos(w * t)
    X[:, 1] = 1.2  # above the harness: no vertical force
    return t, X, w


def test_work_of_a_pure_spring_over_a_closed_cycle_is_zero():
    t, X, _ = _cycle()
    spring = AidParams.default().replace(pitch_damping=0.0)
    w = aid_work(t, X, spring)
    assert abs(w.work) < 1e-6
    assert w.positive_work == pytest.approx(0.5 * 1000.0 * 0.2**2 * 2, rel=1e-3)  # two quarter cycles of release
    assert np.abs(w.power).max() > 1.0


def test_work_of_the_damper_over_a_cycle():
    t, X, om = _cycle()
    damper = AidParams.default().replace(pitch_stiffness=0.0)
    w = aid_work(t, X, damper, heel_strikes=np.array([0.0, 0.5, 1.0]))
    want = -180.0 * (0.2 * om) ** 2 * 0.5  # -c ∫ θ̇² dt over one period
    assert w.work == pytest.approx(want, rel=1e-4)
    assert w.positive_work == 0.0
    np.testing.assert_allclose(w.stride_work, [want / 2, want / 2], rtol=1e-3)
    assert w.stride_work.sum() == pytest.approx(w.work, rel=1e-9)
    assert np.all(w.stride_positive_work == 0.0)


def test_work_of_the_pitch_spring_on_a_falling_body_is_minus_its_energy_change():
    """On a simulated run (the passive body with the pitch spring only, no harness) the recorded work of the spring
    is −Δ(½ k θ²), whatever the body did in between."""
    aid = AidParams.default().replace(pitch_stiffness=300.0, pitch_damping=0.0, height_stiffness=0.0,
                                      height_damping=0.0)  # fmt: skip
    model = Gait2de(aid=aid)
    t, X = simulate(model, model.initial_state(), lambda t: ZERO, 1.0, 0.001)
    th = X[:, 2]
    assert np.abs(th).max() > 0.05  # the trunk did move
    w = aid_work(t, X, aid)
    assert w.work == pytest.approx(-0.5 * 300.0 * (th[-1] ** 2 - th[0] ** 2), rel=2e-3, abs=1e-3)


# ---- bad input ------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("aid", -0.1),
        ("aid", 1.5),
        ("aid", math.nan),
        ("pitch_stiffness", -1.0),
        ("pitch_damping", -1.0),
        ("bw_fraction", 1.2),
        ("bw_fraction", -0.2),
        ("height_stiffness", -5.0),
        ("height_damping", -5.0),
        ("guide_damping", -1.0),
        ("guide_speed", math.inf),
    ],
)
def test_bad_parameters_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=rf"AidParams\.{field}"):
        AidParams.default().replace(**{field: value})


def test_bad_arguments_raise():
    with pytest.raises(ConfigError, match="unknown field"):
        AidParams.default().replace(strength=1.0)
    with pytest.raises(TypeError, match="aid"):
        Gait2de(aid=0.5)
    with pytest.raises(TypeError, match="aid"):
        pack_aid({"aid": 1.0})
    with pytest.raises(ValueError, match="x: expected shape"):
        aid_loads(np.zeros(9), AidParams.default())
    t, X, _ = _cycle()
    with pytest.raises(ValueError, match="heel_strikes"):
        aid_work(t, X, AidParams.default(), heel_strikes=np.array([0.5, 2.0]))
    with pytest.raises(ValueError, match="X: expected shape"):
        aid_work(t, X[:-1], AidParams.default())


def test_the_packaged_file_is_strict(tmp_path):
    text = (resources.files("nms_gym.body") / "aid.toml").read_text()
    bad = tmp_path / "aid.toml"
    bad.write_text(text + "\nextra_gain = 1.0\n")
    with pytest.raises(ConfigError, match="extra_gain"):
        AidParams.from_toml(bad)
    neg = tmp_path / "neg.toml"
    neg.write_text(text.replace("aid = 1.0", "aid = -1.0"))
    with pytest.raises(ConfigError, match=r"AidParams\.aid"):
        AidParams.from_toml(neg)


def test_closed_loop_takes_the_aid():
    from nms_gym.loop import ClosedLoop

    aid = AidParams.default().at(0.3)
    loop = ClosedLoop(aid=aid)
    assert loop.body.aid is aid
    assert loop.with_body_params(Gait2deParams.default()).body.aid is aid
    np.testing.assert_array_equal(loop.body.packed[:S_AID], ClosedLoop().body.packed[:S_AID])


def test_the_compiled_closed_loop_gets_the_aid():
    """The loop's compiled code is not edited for the aid: the body handle carries it. A free trunk without ground
    (the loop starts the trunk upright, hip at 0.9538 m): without aid the body falls freely (g t²/2 = 0.31 m in
    0.25 s: 0.646 m); the harness spring (slack at 0.95 m) holds it up (measured 0.812 m at 0.25 s); a level-0 aid is
    the loop without aid bit for bit."""
    import dataclasses

    from nms_gym.loop import ClosedLoop, LoopConfig

    cfg = dataclasses.replace(LoopConfig.hip_swing(), fixed_trunk=None, ground_contact=False)
    free = ClosedLoop(cfg).simulate(0.25)
    zero = ClosedLoop(cfg, aid=AidParams.default().at(0.0)).simulate(0.25)
    aided = ClosedLoop(cfg, aid=AidParams.default()).simulate(0.25)
    np.testing.assert_array_equal(zero.y, free.y)
    assert free.x[0, 1] == pytest.approx(0.9538)
    assert free.x[-1, 1] == pytest.approx(0.9538 - 0.5 * 9.81 * 0.25**2, abs=0.01)
    assert aided.x[-1, 1] == pytest.approx(0.812, abs=0.005)


def test_a_network_file_declares_its_aid(tmp_path):
    """A network file's ``[aid]`` table overrides fields of the packaged aid (here the level) and the loop built from
    it carries that aid; an aid on a held trunk, an unknown aid field and a non-table ``aid`` are errors naming the
    field."""
    from nms_gym.loop import ClosedLoop, LoopConfig

    src = (resources.files("nms_gym.loop") / "hip_swing_v1.toml").read_text()
    free = src.replace("fixed_trunk = [0.0, 1.0, 0.0]", "fixed_trunk = []")
    assert free != src  # (the packaged file holds the trunk; this test frees it)
    path = tmp_path / "free_aided.toml"
    path.write_text(free + "\n[aid]\naid = 0.4\n")
    cfg = LoopConfig.from_toml(path)
    assert cfg.aid == AidParams.default().at(0.4)
    assert ClosedLoop(cfg).body.aid == cfg.aid
    path.write_text(free)
    assert LoopConfig.from_toml(path).aid is None
    for text, message in (
        (src + "\n[aid]\naid = 0.4\n", "LoopConfig.aid: the equilibrium aid acts on a free trunk"),
        (free + "\n[aid]\nstiffness = 3.0\n", "aid: AidParams: unknown field"),
        ("aid = 0.4\n" + free, "aid: expected a table"),
        (free + "\n[aid]\naid = -1.0\n", "AidParams.aid"),
    ):
        path.write_text(text)
        with pytest.raises(ConfigError, match=message):
            LoopConfig.from_toml(path)
