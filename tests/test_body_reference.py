"""gait2de against the original: 256 reference vectors and the result21 walking solution."""

from __future__ import annotations

import numpy as np
import pytest

from nms_gym.body import Gait2de, layout

TOL = 1e-9


def _columns(header, data, prefix, n):
    idx = [i for i, h in enumerate(header) if h.startswith(prefix)]
    assert len(idx) == n, (prefix, len(idx))
    return data[:, idx]


@pytest.fixture(scope="module")
def cases(reference_vectors):
    header, data, names = reference_vectors
    has_m = data[:, header.index("has_M")] == 1
    x = np.hstack(
        [_columns(header, data, p, 9) for p in ("q_", "qd_")] + [_columns(header, data, p, 16) for p in ("Lce_", "a_")]
    )
    u = _columns(header, data, "u_", 16)
    m = _columns(header, data, "M_", 9)
    ref = {
        "xdot": _columns(header, data, "xdot_", 50),
        "grf": _columns(header, data, "grf_", 6),
        "stick": _columns(header, data, "stick_", 20),
        "muscle_forces": _columns(header, data, "force_", 16),
        "joint_moments": _columns(header, data, "mom_", 6),
    }
    return names, has_m, x, u, m, ref


def _rel_err(got, ref):
    return np.abs(got - ref) / np.maximum(1.0, np.abs(ref))


@pytest.mark.parametrize("output", ["xdot", "grf", "stick", "muscle_forces", "joint_moments"])
def test_reference_vectors_each_output(cases, output):
    names, has_m, x, u, m, ref = cases
    model = Gait2de()
    errs = []
    for i in range(len(names)):
        out = model.dynamics(x[i], u[i], m[i] if has_m[i] else None)
        errs.append(_rel_err(getattr(out, output), ref[output][i]).max())
    errs = np.array(errs)
    worst = int(np.argmax(errs))
    assert errs.max() <= TOL, f"{output}: max rel err {errs.max():.3e} in case {names[worst]}"


def test_reference_case_kinds_present(cases):
    names = cases[0]
    assert len(names) == 256
    for kind in ("standing_passive_eq", "beyond_ROM_withM", "freefall_posture", "squat_posture"):
        assert kind in names


def test_batched_equals_single(cases):
    _names, has_m, x, u, m, _ref = cases
    model = Gait2de()
    sel = has_m
    batched = model.dynamics(x[sel], u[sel], m[sel])
    single = np.array([model.dynamics(x[i], u[i], m[i]).xdot for i in np.flatnonzero(sel)])
    np.testing.assert_array_equal(batched.xdot, single)
    # arbitrary leading shape (2, 128) without loads
    b2 = model.dynamics(x.reshape(2, 128, 50), u.reshape(2, 128, 16))
    s2 = np.array([model.dynamics(x[i], u[i]).grf for i in range(256)]).reshape(2, 128, 6)
    np.testing.assert_array_equal(b2.grf, s2)


def test_walking_solution_satisfies_collocation(walking_result21):
    """Midpoint collocation of the verified 400-node walking solution: (x[k+1]-x[k])/h = f(xbar, ubar)."""
    _header, data, _ = walking_result21
    x = data[:, :50]
    u = data[:, 50:66]
    assert x.shape == (400, 50) and u.shape == (400, 16)
    h = 0.642 / 400
    xm = 0.5 * (x[1:] + x[:-1])
    um = 0.5 * (u[1:] + u[:-1])
    f = Gait2de().dynamics(xm, um).xdot
    res = np.abs((x[1:] - x[:-1]) / h - f)
    assert res.max() <= 1e-4, res.max()
    assert np.median(res) < 1e-6
    # periodic wrap-around: the node after the last is the first mirrored, hip x advanced by 0.7062 m
    mirror = x[0].copy()
    for sl in (slice(3, 6), slice(12, 15)):
        a, b = sl, slice(sl.start + 3, sl.stop + 3)
        mirror[a], mirror[b] = x[0][b], x[0][a]
    for base in (18, 34):
        mirror[base : base + 8], mirror[base + 8 : base + 16] = x[0][base + 8 : base + 16], x[0][base : base + 8]
    mirror[0] += 1.1 * 0.642
    um0 = np.concatenate([u[0][8:], u[0][:8]])
    fw = Gait2de().dynamics(0.5 * (x[-1] + mirror), 0.5 * (u[-1] + um0)).xdot
    assert np.abs((mirror - x[-1]) / h - fw).max() < 1e-4


def test_layout_names():
    assert len(layout.STATE_NAMES) == 50
    assert layout.muscle_index("R_Iliopsoas") == 0 and layout.muscle_index("L_TibialisAnterior") == 15
    with pytest.raises(ValueError, match="unknown muscle"):
        layout.muscle_index("Psoas")
