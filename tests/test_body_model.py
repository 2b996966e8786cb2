"""gait2de model object: parameters, held trunk, Jacobians, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from nms_gym._config import ConfigError
from nms_gym.body import Gait2de, Gait2deParams, layout


@pytest.fixture(scope="module")
def rng():
    return np.random.default_rng(7)


def _random_state(rng, n=None):
    shape = (n,) if n else ()
    x = np.zeros((*shape, 50))
    x[..., 0] = rng.uniform(-1, 1, shape)
    x[..., 1] = rng.uniform(0.85, 1.1, shape)
    x[..., 2] = rng.uniform(-0.3, 0.3, shape)
    x[..., 3:9] = rng.uniform(-1, 1, (*shape, 6))
    x[..., 9:18] = rng.uniform(-3, 3, (*shape, 9))
    x[..., 18:34] = rng.uniform(0.6, 1.5, (*shape, 16))
    x[..., 34:50] = rng.uniform(0, 1, (*shape, 16))
    return x


def test_default_parameters_match_the_paper_table():
    p = Gait2deParams.default()
    il, gl = p.muscle_by_name("R_Iliopsoas"), p.muscle_by_name("R_Glutei")
    assert (il.fmax, il.lceopt, il.pee_slack, il.see_slack, il.L0, il.d_hip) == (1500, 0.102, 1.2, 0.142, 0.248, 0.05)
    assert (gl.fmax, gl.lceopt, gl.pee_slack, gl.see_slack, gl.L0, gl.d_hip) == (3000, 0.2, 1.2, 0.157, 0.271, -0.062)
    s = p.segments
    total = s.trunk.mass + 2 * (s.thigh.mass + s.shank.mass + s.foot.mass)
    assert total == pytest.approx(75.0, abs=1e-12)
    assert p.muscle.width == 0.56 and len(p.muscles) == 16


def test_override_and_scale():
    p = Gait2deParams.default()
    q = p.override({"joints.k1_linear": 2.5, "muscles.L_Soleus.fmax": 100.0})
    assert q.joints.k1_linear == 2.5 and q.muscle_by_name("L_Soleus").fmax == 100.0
    assert q.muscle_by_name("R_Soleus").fmax == 4000.0
    r = p.scale_muscles("fmax", {"R_Glutei": 0.5})
    assert r.muscle_by_name("R_Glutei").fmax == 1500.0
    with pytest.raises(ConfigError, match=r"unknown key .joints\.k9."):
        p.override({"joints.k9": 1.0})
    with pytest.raises(ConfigError, match="muscles"):
        p.override({"muscles.R_Psoas.fmax": 1.0})
    with pytest.raises(ConfigError, match="fmax"):
        p.override({"muscles.R_Glutei.fmax": -1.0})
    # a weaker R Glutei (taut tendon) changes its force and the R hip moment, no other muscle
    x = Gait2de().initial_state()
    x[layout.ACT] = 0.5
    x[layout.state_index("Lce_R_Glutei")] = 0.55  # SEE stretched by 4 mm
    u = np.full(16, 0.5)
    o0, o1 = Gait2de().dynamics(x, u), Gait2de(r).dynamics(x, u)
    assert o1.muscle_forces[1] < o0.muscle_forces[1] - 100.0
    assert np.array_equal(np.delete(o0.muscle_forces, 1), np.delete(o1.muscle_forces, 1))
    assert o1.joint_moments[0] != o0.joint_moments[0] and np.array_equal(o0.joint_moments[1:], o1.joint_moments[1:])


def test_parameter_file_errors(tmp_path):
    from importlib import resources

    text = (resources.files("nms_gym.body") / "gait2de.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("friction = 1.0", "friction = 1.0\nfrictoin = 2.0"))
    with pytest.raises(ConfigError, match="frictoin"):
        Gait2deParams.from_toml(bad)
    bad.write_text(text.replace("v0 = 0.01", ""))
    with pytest.raises(ConfigError, match="missing key 'v0'"):
        Gait2deParams.from_toml(bad)
    bad.write_text(text.replace('name = "Soleus"', 'name = "Soleu"'))
    with pytest.raises(ConfigError, match="Soleus"):
        Gait2deParams.from_toml(bad)
    bad.write_text(text.replace("mass = 7.5", 'mass = "heavy"'))
    with pytest.raises(ConfigError, match=r"segments\.thigh\.mass"):
        Gait2deParams.from_toml(bad)


def test_held_trunk_matches_free_model_with_cancelling_trunk_loads(rng):
    """Free model + the trunk loads (M1, M2 at the trunk CM, M3) that cancel the trunk accelerations gives the
    held-trunk leg accelerations."""
    held = (0.1, 1.0, 0.05)
    fixed = Gait2de(fixed_trunk=held)
    free = Gait2de()
    for _ in range(20):
        x = _random_state(rng)
        x[0:3] = held
        x[9:12] = 0.0
        u = rng.uniform(0, 1, 16)
        m = np.zeros(9)
        for _newton in range(3):  # the trunk accelerations are affine in (M1, M2, M3): Newton converges at once
            acc0 = free.dynamics(x, u, m).xdot[9:12]
            B = np.empty((3, 3))
            for k in range(3):
                probe = m.copy()
                probe[k] += 1000.0
                B[:, k] = (free.dynamics(x, u, probe).xdot[9:12] - acc0) / 1000.0
            m[:3] += np.linalg.solve(B, -acc0)
        out_free = free.dynamics(x, u, m)
        out_fixed = fixed.dynamics(x, u)
        scale = np.abs(out_fixed.xdot[12:18]).max()
        assert np.abs(out_free.xdot[9:12]).max() < 1e-10 * max(1.0, scale)
        np.testing.assert_allclose(out_fixed.xdot[12:18], out_free.xdot[12:18], rtol=1e-9, atol=1e-9 * scale)
        assert np.all(out_fixed.xdot[[0, 1, 2, 9, 10, 11]] == 0.0)
        np.testing.assert_array_equal(out_fixed.xdot[18:], out_free.xdot[18:])


def test_held_trunk_ignores_trunk_entries_of_x(rng):
    fixed = Gait2de(fixed_trunk=(0.0, 1.0, 0.0))
    x = _random_state(rng)
    y = x.copy()
    y[0:3] = (5.0, -2.0, 1.0)
    y[9:12] = (3.0, 3.0, 3.0)
    np.testing.assert_array_equal(fixed.dynamics(x, np.zeros(16)).xdot, fixed.dynamics(y, np.zeros(16)).xdot)


def test_lce_jacobian_diagonal_matches_finite_differences(rng):
    model = Gait2de()
    for _ in range(10):
        x = _random_state(rng)
        u = rng.uniform(0, 1, 16)
        jd = model.lce_jacobian_diagonal(x, u)
        eps = 1e-7
        for i in range(16):
            xp, xm = x.copy(), x.copy()
            xp[18 + i] += eps
            xm[18 + i] -= eps
            fd = (model.dynamics(xp, u).xdot[18 + i] - model.dynamics(xm, u).xdot[18 + i]) / (2 * eps)
            assert fd == pytest.approx(jd[i], rel=1e-5, abs=1e-4 * max(1.0, abs(jd[i])))


def test_equilibrium_initial_state_is_isometric():
    for model in (Gait2de(), Gait2de(fixed_trunk=(0.0, 1.0, 0.0))):
        for a in (0.0, 0.3):
            x = model.initial_state(a=a)
            xdot = model.dynamics(x, np.full(16, a)).xdot
            assert np.abs(xdot[layout.LCE]).max() < 1e-8
            assert np.abs(xdot[layout.ACT]).max() == 0.0


def test_equilibrium_batched_equals_single(rng):
    model = Gait2de(fixed_trunk=(0.0, 1.0, 0.0))
    q = np.zeros((3, 9))
    q[:, 3:] = rng.uniform(-0.5, 0.5, (3, 6))
    a = rng.uniform(0, 0.5, (3, 16))
    batched = model.equilibrium_lce(q, a)
    for i in range(3):
        np.testing.assert_array_equal(batched[i], model.equilibrium_lce(q[i], a[i]))
    with pytest.raises(ValueError, match="q: expected shape"):
        model.equilibrium_lce(np.zeros(8))


def test_batched_any_leading_shape_equals_single(rng):
    model = Gait2de(fixed_trunk=(0.0, 1.0, 0.0))
    x = _random_state(rng, 24).reshape(2, 3, 4, 50)
    u = rng.uniform(0, 1, (2, 3, 4, 16))
    m = rng.normal(0, 10, (2, 3, 4, 9))
    out = model.dynamics(x, u, m)
    for idx in np.ndindex(2, 3, 4):
        one = model.dynamics(x[idx], u[idx], m[idx])
        for name in ("xdot", "grf", "stick", "muscle_forces", "joint_moments"):
            np.testing.assert_array_equal(getattr(out, name)[idx], getattr(one, name))
    assert out.xdot.shape == (2, 3, 4, 50) and out.grf.shape == (2, 3, 4, 6) and out.stick.shape == (2, 3, 4, 20)


@pytest.mark.parametrize(
    ("x_shape", "u_shape", "m_shape", "name"),
    [
        ((49,), (16,), None, "x"),
        ((50,), (15,), None, "u"),
        ((50,), (16,), (8,), "M"),
        ((3, 50), (2, 16), None, "u"),
        ((3, 50), (3, 16), (3, 6), "M"),
    ],
)
def test_bad_shapes_name_the_argument(x_shape, u_shape, m_shape, name):
    model = Gait2de()
    m = None if m_shape is None else np.zeros(m_shape)
    with pytest.raises(ValueError, match=rf"^{name}: expected shape"):
        model.dynamics(np.zeros(x_shape), np.zeros(u_shape), m)


def test_non_finite_inputs_are_rejected():
    model = Gait2de()
    x = model.initial_state()
    bad = x.copy()
    bad[layout.state_index("q_R_knee")] = np.nan
    with pytest.raises(ValueError, match=r"x: non-finite values in entries \['q_R_knee'\]"):
        model.dynamics(bad, np.zeros(16))
    u = np.zeros(16)
    u[3] = np.inf
    with pytest.raises(ValueError, match=r"u: non-finite.*R_Rectus"):
        model.dynamics(x, u)
    with pytest.raises(ValueError, match=r"batch index \(1,\)"):
        model.dynamics(np.stack([x, bad]), np.zeros((2, 16)))
    with pytest.raises(ValueError, match="M: non-finite"):
        model.dynamics(x, np.zeros(16), np.full(9, np.nan))
    with pytest.raises(ValueError, match="fixed_trunk"):
        Gait2de(fixed_trunk=(0.0, 1.0))


def test_the_fibre_compressive_element_stops_a_ce_short_of_zero_and_is_off_by_default():
    """gait2de as published has no compressive element (the option off: its packed length is 0, every reference
    vector unchanged, tests/test_body_reference.py). On (Millard et al. 2013's 0.5 Lceopt, 2 Fmax/Lceopt²), a fully
    excited CE against a slack tendon still shortens above 0.5 Lceopt as before, but below it the element's force
    turns it around before zero length: at 0.1 Lceopt the CE lengthens where without it it shortens at speed; its CE
    Jacobian matches finite differences there."""
    from nms_gym.body.params import S_KCOMP, S_LCMIN

    off, on = Gait2de(), Gait2de(Gait2deParams.default().override({"muscle.fiber_compression": True}))
    assert off.packed[S_LCMIN] == 0.0 and on.packed[S_LCMIN] == 0.5 and on.packed[S_KCOMP] == 2.0
    x = np.zeros(layout.NSTATES)
    x[1] = 1.0
    x[layout.dof_index("R_hip")], x[layout.dof_index("R_knee")] = -0.5, -2.0  # hamstrings short: tendon slack
    u = np.zeros(layout.NMUS)
    ham = layout.MUSCLE_NAMES.index("R_Hamstrings")
    x[layout.ACT.start + ham] = u[ham] = 1.0
    x[layout.LCE] = off.equilibrium_lce(x[: layout.NDOF])
    row = layout.LCE.start + ham
    for lce in (0.8, 0.6):  # above the element: identical
        x[row] = lce
        assert on.dynamics(x, u).xdot[row] == off.dynamics(x, u).xdot[row]
    x[row] = 0.1  # far shorter than the slack tendon allows: the CE would shorten on to zero without the element
    v_off, v_on = off.dynamics(x, u).xdot[row], on.dynamics(x, u).xdot[row]
    assert v_off < -1.0 and v_on > 0.0, (v_off, v_on)
    h = 1e-6
    xp, xm = x.copy(), x.copy()
    xp[row] += h
    xm[row] -= h
    fd = (on.dynamics(xp, u).xdot[row] - on.dynamics(xm, u).xdot[row]) / (2 * h)
    assert on.lce_jacobian_diagonal(x, u)[ham] == pytest.approx(fd, rel=1e-5)
    with pytest.raises(ConfigError, match="compression_length"):
        Gait2deParams.default().override({"muscle.compression_length": 1.2})
