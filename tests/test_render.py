"""The stick-figure renderer (Pillow): the pictures of the 0.3 rasteriser within a pixel tolerance, frame format,
what is drawn where, validation, follow mode, 'human' mode."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nms_gym import render as R
from nms_gym.render import BACKGROUND, STANDING_STICK, RenderConfig, StickFigureRenderer

# gait2de standing with every joint angle 0 and the hip at (0, 0.9538), from the model's geometry (thigh 0.441 m,
# shank 0.4428 m, ankle 0.07 m above the sole, heel 0.06 m behind and toe 0.15 m ahead of the ankle, trunk CM
# 0.3155 m above the hip); stick order TrunkCM, Hip, RKnee, RAnkle, RHeel, RToe, LKnee, LAnkle, LHeel, LToe.
STAND = np.array(
    [
        0.0, 1.2693, 0.0, 0.9538,  # TrunkCM, Hip
        0.0, 0.5128, 0.0, 0.07, -0.06, 0.0, 0.15, 0.0,  # RKnee, RAnkle, RHeel, RToe
        0.0, 0.5128, 0.0, 0.07, -0.06, 0.0, 0.15, 0.0,  # LKnee, LAnkle, LHeel, LToe
    ]
)  # fmt: skip
ZERO = np.zeros(16)
BG = np.array(BACKGROUND, dtype=np.uint8)


def flex_right_hip(stick: np.ndarray, angle: float) -> np.ndarray:
    """The stick with the whole right leg turned about the hip by ``angle`` (rad, + = flexion: knee forward)."""
    p = np.array(stick, dtype=float).reshape(10, 2)
    c, s = np.cos(angle), np.sin(angle)
    p[2:6] = (p[2:6] - p[1]) @ np.array([[c, -s], [s, c]]).T + p[1]
    return p.ravel()


def pixel(r: StickFigureRenderer, frame: np.ndarray, xy) -> np.ndarray:
    col, row = r.world_to_pixel(np.asarray(xy, dtype=float))
    return frame[int(row), int(col)].astype(int)


@pytest.fixture(scope="module")
def renderer() -> StickFigureRenderer:
    return StickFigureRenderer()


@pytest.fixture(scope="module")
def standing(renderer) -> np.ndarray:
    return renderer.render(STAND, ZERO)


# ---- frame format and layout -------------------------------------------------------------------------------------


def test_standing_constant_matches_the_numbers():
    np.testing.assert_array_equal(STANDING_STICK, STAND)
    assert not STANDING_STICK.flags.writeable


def test_standing_numbers_match_the_body_model():
    body = pytest.importorskip("nms_gym.body")
    model = body.Gait2de()
    x = model.initial_state(np.array([0.0, 0.9538, 0, 0, 0, 0, 0, 0, 0]))
    np.testing.assert_allclose(model.dynamics(x, ZERO).stick, STAND, atol=1e-12)
    # and the rigid rotation used below for the flexed pose is what the model gives for R hip = 0.5 rad
    x[3] = 0.5
    np.testing.assert_allclose(model.dynamics(x, ZERO).stick, flex_right_hip(STAND, 0.5), atol=1e-12)


@pytest.mark.parametrize(("w", "h"), [(480, 480), (640, 360), (64, 64), (200, 333)])
def test_shape_dtype_and_fresh_array(w, h):
    r = StickFigureRenderer(width=w, height=h)
    f1 = r.render(STAND, ZERO)
    assert f1.shape == (h, w, 3) and f1.dtype == np.uint8 and f1.flags.c_contiguous
    f2 = r.render(STAND, ZERO)
    assert f2 is not f1 and not np.shares_memory(f1, f2)
    np.testing.assert_array_equal(f1, f2)


def test_background_where_nothing_is_drawn(renderer, standing):
    for row, col in [(0, 0), (0, 479), (100, 30), (300, 440)]:
        np.testing.assert_array_equal(standing[row, col], BG)
    # nothing but background well above the ground, away from the figure
    left = standing[:400, :150]
    assert np.all(left == BG)


def test_ground_row_is_coloured(renderer, standing):
    _, row = renderer.world_to_pixel(np.array([0.7, 0.0]))
    ground = standing[int(row), 20:460]
    assert np.all(ground.astype(int).sum(axis=1) < BG.astype(int).sum() - 150)  # the dark ground line
    assert np.all(standing[int(row) - 8, 20:150] == BG)  # air just above it
    below = standing[int(row) + 3 :, :]  # the ground band
    assert below.size and np.all(below.astype(int).sum(axis=-1) < BG.astype(int).sum() - 20)


def test_limbs_trunk_head_and_feet_are_drawn(renderer, standing):
    p = STAND.reshape(10, 2)
    hip, knee, ankle = p[1], p[2], p[3]
    for f in np.linspace(0.1, 0.9, 9):
        for a, b in ((hip, knee), (knee, ankle)):
            c = pixel(renderer, standing, a + f * (b - a))
            assert np.abs(c - BG).sum() > 150, (f, c)
    right = np.array(R.RIGHT_LEG)
    assert np.abs(pixel(renderer, standing, hip + 0.5 * (knee - hip)) - right).max() <= 2  # right leg in front
    trunk = np.array(R.TRUNK_COLOUR)
    top = hip + R.TRUNK_EXTENT * (p[0] - hip)
    assert np.abs(pixel(renderer, standing, hip + 0.5 * (top - hip)) - trunk).max() <= 2
    head = top + np.array([0.0, R.HEAD_GAP + R.HEAD_RADIUS])
    assert np.abs(pixel(renderer, standing, head) - trunk).max() <= 2
    assert np.abs(pixel(renderer, standing, [0.04, 0.02]) - right).max() <= 2  # inside the foot triangle


def test_left_leg_is_lighter_and_behind():
    r = StickFigureRenderer()
    left_only = STAND.copy()
    left_only[2:12] = flex_right_hip(STAND, 0.8)[2:12]  # move the right leg out of the way
    f = r.render(left_only, ZERO)
    mid_thigh = STAND.reshape(10, 2)[1] + 0.5 * (STAND.reshape(10, 2)[6] - STAND.reshape(10, 2)[1])
    c = pixel(r, f, mid_thigh)
    assert np.abs(c - np.array(R.LEFT_LEG)).max() <= 2
    assert c.sum() > np.array(R.RIGHT_LEG).sum() + 150
    # standing: both legs coincide and the right one hides the left
    assert np.abs(pixel(r, r.render(STAND, ZERO), mid_thigh) - np.array(R.RIGHT_LEG)).max() <= 2


def test_muscle_colour_follows_activation(renderer):
    i = 1  # R_Glutei: clear of the limbs and of the other muscles at its midpoint when standing
    mid = R.muscle_attachments(STAND)[i].mean(axis=0)
    a = ZERO.copy()
    c0 = pixel(renderer, renderer.render(STAND, a), mid)
    a[i] = 1.0
    c1 = pixel(renderer, renderer.render(STAND, a), mid)
    assert np.abs(c0 - BG).sum() > 60 and np.abs(c1 - BG).sum() > 60  # drawn either way
    assert c1[0] - c1[2] > c0[0] - c0[2] + 150  # redder: more red relative to blue
    assert c1[0] > c0[0] and c1[2] < c0[2]
    np.testing.assert_allclose(c1, R.activation_colour(1.0), atol=3)
    np.testing.assert_allclose(c0, R.activation_colour(0.0), atol=3)


def test_activation_ramp_is_monotone_in_luminance_and_redness():
    lum_w = np.array([0.2126, 0.7152, 0.0722])  # relative luminance weights (on sRGB values: a proxy)
    fine = np.array([R.activation_colour(a) for a in np.linspace(0, 1, 200)], dtype=float)
    assert np.all(np.diff(fine @ lum_w) < 0.8)  # non-increasing up to the rounding to integer channels
    coarse = np.array([R.activation_colour(a) for a in np.linspace(0, 1, 11)], dtype=float)
    lum = coarse @ lum_w
    assert np.all(np.diff(lum) < 0) and lum[0] - lum[-1] > 60
    assert np.all(np.diff(coarse[:, 0] - coarse[:, 2]) > 0)  # ever redder
    assert R.activation_colour(-3.0) == R.activation_colour(0.0) and R.activation_colour(7.0) == R.activation_colour(1)


def test_activations_are_clipped(renderer):
    a = np.linspace(-1.0, 2.0, 16)
    np.testing.assert_array_equal(renderer.render(STAND, a), renderer.render(STAND, np.clip(a, 0, 1)))


def test_muscle_attachments_sit_off_the_limbs():
    m = R.muscle_attachments(STAND)
    assert m.shape == (16, 2, 2)
    np.testing.assert_allclose(m[:8], m[8:])  # standing: both legs alike
    # standing, facing +x: iliopsoas/rectus/vasti/tibialis anterior in front (x > 0), the rest behind (x < 0)
    front = [0, 3, 4, 7]
    for k in range(8):
        xs = m[k, :, 0]
        assert np.all(xs > 0.01) if k in front else np.all(xs < -0.01), (k, xs)
    np.testing.assert_allclose(m[0, 0], [0.03, 0.9538 + 0.11])  # iliopsoas origin: 0.11 m up the trunk, anterior
    np.testing.assert_allclose(m[0, 1], [0.035, 0.9538 - 0.25 * 0.441])  # a quarter down the thigh


def test_deterministic_across_instances():
    st = flex_right_hip(STAND, 0.5)
    a = np.random.default_rng(1).random(16)
    f1 = StickFigureRenderer().render(st, a, text="t = 1.00 s")
    f2 = StickFigureRenderer().render(st, a, text="t = 1.00 s")
    np.testing.assert_array_equal(f1, f2)


def test_flexed_hip_moves_the_right_thigh_forward(renderer, standing):
    st = flex_right_hip(STAND, 0.5)
    f = renderer.render(st, ZERO)
    p = st.reshape(10, 2)
    for frac in (0.3, 0.6, 0.9):
        q = p[1] + frac * (p[2] - p[1])
        assert np.abs(pixel(renderer, f, q) - np.array(R.RIGHT_LEG)).max() <= 2
        if frac > 0.5:  # well forward of the standing figure: background there before
            assert np.all(pixel(renderer, standing, q) == BG)
    assert not np.array_equal(f, standing)


def test_text_overlay():
    r = StickFigureRenderer()
    plain = r.render(STAND, ZERO)
    with_text = r.render(STAND, ZERO, text="t = 1.23 s\nreward 0.5 ~unknown~")
    diff = np.any(with_text != plain, axis=-1)
    rows, cols = np.nonzero(diff)
    assert rows.size > 50 and rows.max() < 60 and cols.min() < 20  # top left only
    np.testing.assert_array_equal(r.render(STAND, ZERO, text=""), plain)
    np.testing.assert_array_equal(r.render(STAND, ZERO, text=None), plain)
    StickFigureRenderer(width=64, height=64).render(STAND, ZERO, text="a very long line " * 10)  # clipped, no error


# ---- geometry, follow mode, clipping ---------------------------------------------------------------------------


def test_view_is_fitted_without_distortion():
    r = StickFigureRenderer(width=640, height=360, view=((-0.9, 0.9), (-0.05, 1.75)))
    assert r.config.scale == pytest.approx(200.0)
    (c0, r0), (c1, r1) = r.world_to_pixel(np.array([[-0.9, -0.05], [0.9, 1.75]]))
    assert (c0 + c1) / 2 == pytest.approx(320) and (r0 + r1) / 2 == pytest.approx(180)
    assert r0 - r1 == pytest.approx(360) and c1 - c0 == pytest.approx(360)  # x has spare room, centred


def test_follow_mode_keeps_the_figure_centred():
    r = StickFigureRenderer(follow=True)
    shifted = STAND.copy()
    shifted[0::2] += 5.0  # a multiple of the 0.5 m tick spacing: the frame must be identical
    np.testing.assert_array_equal(r.render(shifted, ZERO), r.render(STAND, ZERO))
    shifted[0::2] += 0.25  # half a tick: the figure is the same, the ticks have moved
    f1, f2 = r.render(shifted, ZERO), r.render(STAND, ZERO)
    ground_row = int(r.world_to_pixel(np.array([0.0, -0.01]))[1])
    assert not np.array_equal(f1[ground_row], f2[ground_row])
    np.testing.assert_array_equal(f1[: ground_row - 20], f2[: ground_row - 20])


def test_figure_outside_or_across_the_border():
    r = StickFigureRenderer()
    empty = r.render(STAND + np.tile([10.0, 0.0], 10), ZERO)  # far right: nothing of the figure is drawn
    np.testing.assert_array_equal(empty, r.render(STAND + np.tile([-10.0, 0.0], 10), ZERO))
    assert np.all(empty[:400] == BG)
    for dx in (0.85, -0.88, 0.9):  # straddling the left/right borders: clipped, no error
        f = r.render(flex_right_hip(STAND, 0.7) + np.tile([dx, 0.0], 10), np.ones(16))
        assert not np.array_equal(f, empty)
    f = r.render(STAND + np.tile([0.0, 0.5], 10), ZERO)  # head above the top border
    assert not np.all(f[0] == BG)


# ---- validation --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"width": 63}, "width"),
        ({"width": 0}, "width"),
        ({"width": 480.0}, "width"),
        ({"width": True}, "width"),
        ({"height": "480"}, "height"),
        ({"height": 10_000}, "height"),
        ({"view": ((0.9, -0.9), (0.0, 1.8))}, "view"),
        ({"view": ((-0.9, 0.9), (1.0, 1.0))}, "view"),
        ({"view": ((-0.9, 0.9),)}, "view"),
        ({"view": ((-0.9, np.nan), (0.0, 1.8))}, "view"),
        ({"view": "wide"}, "view"),
        ({"follow": "yes"}, "follow"),
    ],
)
def test_bad_config_raises_naming_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=name):
        StickFigureRenderer(**kwargs)
    with pytest.raises(ValueError, match=name):
        RenderConfig(**kwargs)


def test_config_is_frozen_and_normalised():
    r = StickFigureRenderer(width=np.int64(320), height=240, view=[[-1, 1], [0, 2]])
    assert r.config == RenderConfig(width=320, height=240, view=((-1.0, 1.0), (0.0, 2.0)))
    assert type(r.config.width) is int
    with pytest.raises(AttributeError):
        r.config.width = 100  # type: ignore[misc]
    assert "320" in repr(r)


@pytest.mark.parametrize("bad", [np.zeros(19), np.zeros((10, 2)), np.zeros(21)])
def test_bad_stick_shape(renderer, bad):
    with pytest.raises(ValueError, match="stick"):
        renderer.render(bad, ZERO)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_stick(renderer, value):
    st = STAND.copy()
    st[7] = value
    with pytest.raises(ValueError, match=r"stick.*7"):
        renderer.render(st, ZERO)


def test_bad_activations_and_text(renderer):
    with pytest.raises(ValueError, match="activations"):
        renderer.render(STAND, np.zeros(15))
    a = ZERO.copy()
    a[3] = np.nan
    with pytest.raises(ValueError, match="activations"):
        renderer.render(STAND, a)
    with pytest.raises(ValueError, match="text"):
        renderer.render(STAND, ZERO, text=12)  # type: ignore[arg-type]


# ---- the same pictures as the numpy rasteriser it replaced ----------------------------------------------------------


def test_frames_match_the_numpy_rasteriser_within_a_pixel_tolerance():
    """tests/data/render_reference.npz holds the 0.3 renderer's frames (tests/data/make_render_reference.py): the
    Pillow drawing differs only along anti-aliased edges (measured: mean |difference| 0.5-0.8 levels per pixel, 0.4-0.5
    % of the pixels off by more than 40 levels, 8x8-block means at most 16-20), never in what is drawn where."""
    sys.path.insert(0, str(Path(__file__).parent / "data"))
    import make_render_reference as ref_cases

    ref = np.load(Path(__file__).parent / "data" / "render_reference.npz")
    for name, (kw, stick, act) in ref_cases.cases().items():
        frame = StickFigureRenderer(**kw).render(stick, act)
        assert frame.shape == ref[name].shape, name
        d = np.abs(frame.astype(int) - ref[name].astype(int)).max(axis=-1)
        assert d.mean() < 1.5, (name, d.mean())
        assert (d > 40).mean() < 0.01, (name, (d > 40).mean())
        # a coarse view (8x8 blocks) sees no difference: no shape moved or vanished
        h, w = (d.shape[0] // 8) * 8, (d.shape[1] // 8) * 8
        blocks = d[:h, :w].reshape(h // 8, 8, w // 8, 8).mean(axis=(1, 3))
        assert blocks.max() < 40, (name, blocks.max())


# ---- 'human' mode -------------------------------------------------------------------------------------------------


def test_rgb_array_path_never_imports_matplotlib():
    code = (
        "import sys, numpy as np\n"
        "from nms_gym.render import StickFigureRenderer, STANDING_STICK\n"
        "r = StickFigureRenderer(); r.render(STANDING_STICK, np.zeros(16), text='x'); r.close(); r.close()\n"
        "print('matplotlib' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_show_without_interactive_backend_raises_clearly(renderer, standing):
    matplotlib = pytest.importorskip("matplotlib")
    old = matplotlib.get_backend()
    matplotlib.use("Agg", force=True)
    try:
        with pytest.raises(RuntimeError, match=r"interactive matplotlib backend.*'agg'"):
            renderer.show(standing)
    finally:
        matplotlib.use(old, force=True)
    renderer.close()
    renderer.close()


def test_show_without_matplotlib_raises_dependency_not_installed(monkeypatch, standing):
    from gymnasium.error import DependencyNotInstalled

    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(DependencyNotInstalled, match="matplotlib"):
        StickFigureRenderer().show(standing)


def test_show_rejects_bad_frames(renderer):
    with pytest.raises(ValueError, match="frame"):
        renderer.show(np.zeros((10, 10), dtype=np.uint8))
    with pytest.raises(ValueError, match="frame"):
        renderer.show(np.zeros((10, 10, 3), dtype=np.float32))


class _FakePyplot:
    """Records what ``show``/``close`` ask of pyplot, with no window."""

    def __init__(self):
        self.calls: list[str] = []
        self.open: set[int] = set()
        outer = self

        class Im:
            def set_data(self, f):
                outer.calls.append("set_data")

        class Ax:
            def set_axis_off(self):
                pass

            def imshow(self, f, **kw):
                outer.calls.append("imshow")
                return Im()

        class Canvas:
            def draw_idle(self):
                outer.calls.append("draw_idle")

        class Fig:
            number = 7
            canvas = Canvas()

            def add_axes(self, rect):
                return Ax()

        self._fig = Fig

    def figure(self, *a, **kw):
        self.calls.append("figure")
        self.open.add(7)
        return self._fig()

    def fignum_exists(self, n):
        return n in self.open

    def show(self, block=True):
        self.calls.append("show")

    def pause(self, t):
        self.calls.append("pause")

    def close(self, fig):
        self.calls.append("close")
        self.open.discard(fig.number)


def test_show_creates_once_updates_after_and_close_is_idempotent(monkeypatch, standing):
    fake = _FakePyplot()
    monkeypatch.setattr(R, "_import_pyplot", lambda: fake)
    r = StickFigureRenderer()
    assert fake.calls == []  # nothing opened at construction
    r.show(standing)
    r.show(standing)
    assert fake.calls == ["figure", "imshow", "show", "pause", "set_data", "draw_idle", "pause"]
    r.close()
    r.close()
    assert fake.calls.count("close") == 1
    r.show(standing)  # a closed window is recreated
    assert fake.calls.count("figure") == 2
    with r:
        pass
    assert fake.calls.count("close") == 2
