"""Headless stick-figure renderer for the gait2de body (Pillow's ``ImageDraw``), with an optional matplotlib window.

>>> import numpy as np
>>> from nms_gym.render import STANDING_STICK, StickFigureRenderer
>>> r = StickFigureRenderer(width=160, height=160)
>>> frame = r.render(STANDING_STICK, np.zeros(16))
>>> frame.shape, frame.dtype
((160, 160, 3), dtype('uint8'))

What is drawn (world units are metres; the figure faces +x):

* the ground: a line at y = 0 with a lighter band below it and tick marks every 0.5 m;
* the trunk: a thick segment from the hip through the trunk centre of mass, extended to ``TRUNK_EXTENT`` x the
  hip→CM distance, with a head disc above it;
* each leg: thigh (hip→knee), shank (knee→ankle) and a filled foot triangle (ankle, heel, toe); the right leg is
  dark, the left leg light and drawn behind the trunk and the right leg; hip, knees and ankles are light dots;
* the 16 muscles (``layout.MUSCLE_NAMES`` order) as thin lines between approximate attachment points derived from
  the stick points (offsets of a few cm perpendicular to the segments, see ``_MUSCLE_COEF``), coloured by
  activation on a ramp from grey-blue (0) through mauve to red (1) whose luminance falls monotonically, and
  thickening with activation; activations are clipped to [0, 1]; left-leg muscles are half transparent and the
  most active muscles are drawn on top;
* an optional text overlay (Pillow's default TrueType font, scaled to the frame).

Drawing is Pillow's ``ImageDraw`` (lines, ellipses, polygons; translucent fills blended by its ``"RGBA"`` mode) on a
frame ``SUPERSAMPLE`` times the size, box-filtered down: the anti-aliasing. The background and, for a fixed window,
the ground are drawn once per renderer.

The world window ``view`` is fitted into the frame with one scale for x and y (no distortion): the axis with spare
room shows more of the world, centred on the requested window.
"""

from __future__ import annotations

import itertools
import math
import numbers
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .body import layout

__all__ = [
    "BACKGROUND",
    "DEFAULT_VIEW",
    "STANDING_STICK",
    "RenderConfig",
    "StickFigureRenderer",
    "activation_colour",
]

_NSTICK_XY = 2 * layout.NSTICK  # stick output length: x, y of each stick point

#: default world window (m): x range, y range; fits a standing 1.8 m figure with the ground near the bottom.
DEFAULT_VIEW: tuple[tuple[float, float], tuple[float, float]] = ((-0.9, 0.9), (-0.05, 1.75))

#: the stick output (x0, y0, x1, y1, ... in ``layout.STICK_NAMES`` order, m) of gait2de standing with every joint
#: angle 0 and the hip at (0, 0.9538): TrunkCM, Hip, RKnee, RAnkle, RHeel, RToe, LKnee, LAnkle, LHeel, LToe.
STANDING_STICK = np.array(
    [
        0.0, 1.2693,  # TrunkCM
        0.0, 0.9538,  # Hip
        0.0, 0.5128, 0.0, 0.07, -0.06, 0.0, 0.15, 0.0,  # RKnee, RAnkle, RHeel, RToe
        0.0, 0.5128, 0.0, 0.07, -0.06, 0.0, 0.15, 0.0,  # LKnee, LAnkle, LHeel, LToe
    ]
)  # fmt: skip
STANDING_STICK.setflags(write=False)

# ---- geometry of the drawing (m) --------------------------------------------------------------------------------
TRUNK_EXTENT = 1.72  # the trunk line runs from the hip to this multiple of the hip→trunk-CM distance (shoulders)
HEAD_RADIUS = 0.095
HEAD_GAP = 0.035  # from the trunk line's end to the head disc's edge (a neck)
TRUNK_RADIUS = 0.042
LIMB_RADIUS = 0.021
JOINT_DOT_RADIUS = 0.011
HIP_RADIUS = 0.03
MUSCLE_RADIUS = (0.0045, 0.0095)  # at activation 0 and 1
GROUND_RADIUS = 0.004
GROUND_TICK_SPACING = 0.5
GROUND_TICK_LENGTH = 0.03
MIN_RADIUS_PX = 0.6  # never thinner than this on screen (small frames)

# ---- colours (sRGB, 0..255) ---------------------------------------------------------------------------------------
BACKGROUND = (247, 247, 244)
GROUND_FILL = (226, 223, 214)
GROUND_LINE = (110, 105, 95)
TRUNK_COLOUR = (62, 66, 82)
RIGHT_LEG = (48, 52, 68)
LEFT_LEG = (162, 167, 182)
JOINT_DOT = (240, 240, 242)
TEXT_COLOUR = (40, 40, 48)
LEFT_MUSCLE_ALPHA = 0.55

# the activation colour ramp: (activation, rgb) stops, interpolated linearly; luminance falls monotonically
_RAMP_STOPS = (
    (0.0, (140, 162, 192)),  # grey-blue
    (0.35, (182, 138, 168)),  # greyish mauve
    (0.7, (214, 92, 82)),  # warm red
    (1.0, (205, 22, 28)),  # red
)
_RAMP_LEVELS = 128


def _build_ramp(n: int = _RAMP_LEVELS) -> np.ndarray:
    a = np.linspace(0.0, 1.0, n)
    xs = np.array([s[0] for s in _RAMP_STOPS])
    cs = np.array([s[1] for s in _RAMP_STOPS], dtype=np.float64)
    return np.rint(np.stack([np.interp(a, xs, cs[:, k]) for k in range(3)], axis=1)).astype(np.float32)


_RAMP = _build_ramp()
_RAMP.setflags(write=False)


def activation_colour(a: float) -> tuple[int, int, int]:
    """The muscle colour (sRGB 0..255) drawn for activation ``a`` (normalised; clipped to [0, 1])."""
    i = round(float(np.clip(a, 0.0, 1.0)) * (_RAMP_LEVELS - 1))
    r, g, b = _RAMP[i]
    return int(r), int(g), int(b)


# ---- configuration ------------------------------------------------------------------------------------------------


def _is_int(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


@dataclass(frozen=True)
class RenderConfig:
    """Validated renderer settings.

    Attributes:
        width: frame width (pixels, int, 64..8192).
        height: frame height (pixels, int, 64..8192).
        view: world window ``((x_min, x_max), (y_min, y_max))`` in metres, each range finite and increasing. It is
            fitted into the frame with a single scale (no distortion), centred.
        follow: if True the window moves with the hip: its x range is then relative to the hip's x in each frame
            (the ground tick marks show the motion). If False (default) the window is fixed in the world.
    """

    width: int = 480
    height: int = 480
    view: tuple[tuple[float, float], tuple[float, float]] = DEFAULT_VIEW
    follow: bool = False

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if not _is_int(v) or not 64 <= int(v) <= 8192:
                raise ValueError(f"{name}: expected an int in 64..8192 (pixels), got {v!r}")
            object.__setattr__(self, name, int(v))
        try:
            arr = np.asarray(self.view, dtype=np.float64)
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.shape != (2, 2) or not np.all(np.isfinite(arr)):
            raise ValueError(f"view: expected ((x_min, x_max), (y_min, y_max)) in finite metres, got {self.view!r}")
        if not (arr[0, 1] > arr[0, 0] and arr[1, 1] > arr[1, 0]):
            raise ValueError(f"view: each range must be increasing (min < max), got {self.view!r}")
        object.__setattr__(self, "view", ((float(arr[0, 0]), float(arr[0, 1])), (float(arr[1, 0]), float(arr[1, 1]))))
        if not isinstance(self.follow, bool | np.bool_):
            raise ValueError(f"follow: expected a bool, got {self.follow!r}")
        object.__setattr__(self, "follow", bool(self.follow))

    @property
    def scale(self) -> float:
        """Pixels per metre (the same for x and y)."""
        (x0, x1), (y0, y1) = self.view
        return min(self.width / (x1 - x0), self.height / (y1 - y0))


# ---- drawing -----------------------------------------------------------------------------------------------------
SUPERSAMPLE = 3  # the frame is drawn this many times larger and box-filtered down (anti-aliasing)


class _Canvas:
    """Pillow primitives on a supersampled RGB image, in the frame's pixel coordinates (x right, y down, pixel
    centres at +0.5); :meth:`frame` box-filters it down to the frame."""

    def __init__(self, width: int, height: int, base: Image.Image):
        self.w, self.h, self.k = width, height, SUPERSAMPLE
        self.img = base.copy()
        self.draw = ImageDraw.Draw(self.img, "RGBA")

    def _xy(self, x: float, y: float) -> tuple[float, float]:
        # snapped to 1/64 of a supersampled pixel: coordinates that differ by rounding alone (a figure shifted by a
        # whole number of tick spacings in follow mode) draw the same pixels
        return round(x * self.k * 64.0) / 64.0, round(y * self.k * 64.0) / 64.0

    def line(self, ax: float, ay: float, bx: float, by: float, r: float, colour: tuple, alpha: float = 1.0) -> None:
        """A band of half-width ``r`` (pixels) with flat ends (a muscle), blended with opacity ``alpha``."""
        fill = (*colour, round(255 * alpha))
        self.draw.line([self._xy(ax, ay), self._xy(bx, by)], fill=fill, width=max(1, round(2.0 * r * self.k)))

    def capsule(self, ax: float, ay: float, bx: float, by: float, r: float, colour: tuple) -> None:
        """A segment of radius ``r`` (pixels) with round caps."""
        self.line(ax, ay, bx, by, r, colour)
        for x, y in ((ax, ay), (bx, by)):
            self.disc(x, y, r, colour)

    def disc(self, cx: float, cy: float, r: float, colour: tuple) -> None:
        x, y = self._xy(cx, cy)
        rk = r * self.k
        self.draw.ellipse((x - rk, y - rk, x + rk, y + rk), fill=colour)

    def polygon(self, pts: np.ndarray, colour: tuple) -> None:
        self.draw.polygon([self._xy(float(x), float(y)) for x, y in pts], fill=colour)

    def text(self, x: float, y: float, text: str, size: int, colour: tuple, backing: tuple) -> None:
        font = _font(size * self.k)
        at = self._xy(x, y)
        box = self.draw.multiline_textbbox(at, text, font=font, spacing=size * self.k // 3)
        pad = self.k
        self.draw.rectangle((box[0] - pad, box[1] - pad, box[2] + pad, box[3] + pad), fill=backing)
        self.draw.multiline_text(at, text, font=font, fill=colour, spacing=size * self.k // 3)

    def frame(self) -> np.ndarray:
        small = self.img.resize((self.w, self.h), Image.Resampling.BOX)
        return np.ascontiguousarray(np.asarray(small, dtype=np.uint8))


_FONTS: dict[int, Any] = {}


def _font(size: int) -> Any:
    """Pillow's default font at ``size`` pixels (its bundled TrueType face; the bitmap one without FreeType)."""
    if size not in _FONTS:
        try:
            _FONTS[size] = ImageFont.load_default(size=size)
        except (TypeError, OSError):  # Pillow without FreeType: the fixed bitmap font
            _FONTS[size] = ImageFont.load_default()
    return _FONTS[size]


# ---- muscle geometry (m) ------------------------------------------------------------------------------------------
# Each attachment point is a fixed linear combination of one leg's basis vectors: the points hip, knee, ankle, heel,
# toe and the unit vectors t (trunk axis, hip→CM), at (trunk anterior), uth (thigh, distal), nth (thigh anterior),
# ush (shank, distal), nsh (shank anterior), ufoot (ankle→toe), nfoot (foot dorsal) and uheel (heel→ankle). The
# figure faces +x, so "anterior" is the distal direction turned counter-clockwise (at: the trunk axis clockwise).
_MUSCLE_POINTS = (  # (origin, insertion) per muscle, layout.MUSCLES_PER_SIDE order
    ({"hip": 1, "t": 0.11, "at": 0.03}, {"hip": 0.75, "knee": 0.25, "nth": 0.035}),  # Iliopsoas
    ({"hip": 1, "t": 0.05, "at": -0.065}, {"hip": 0.7, "knee": 0.3, "nth": -0.045}),  # Glutei
    ({"hip": 1, "t": 0.01, "at": -0.05}, {"knee": 1, "ush": 0.08, "nsh": -0.035}),  # Hamstrings
    ({"hip": 1, "t": 0.06, "at": 0.055}, {"knee": 1, "ush": 0.07, "nsh": 0.035}),  # Rectus
    ({"hip": 0.55, "knee": 0.45, "nth": 0.045}, {"knee": 1, "ush": 0.08, "nsh": 0.035}),  # Vasti
    ({"knee": 1, "uth": -0.06, "nth": -0.035}, {"heel": 1, "uheel": 0.025}),  # Gastrocnemius
    ({"knee": 1, "ush": 0.30, "nsh": -0.04}, {"heel": 1, "uheel": 0.02, "ufoot": -0.004}),  # Soleus
    ({"knee": 1, "ush": 0.18, "nsh": 0.035}, {"ankle": 0.6, "toe": 0.4, "nfoot": 0.015}),  # TibialisAnterior
)
# internal basis order: 5 points, 5 unit directions, their 5 counter-clockwise normals ("at" = -"nt")
_BASIS = ("hip", "knee", "ankle", "heel", "toe", "t", "uth", "ush", "ufoot", "uheel", "nt", "nth", "nsh", "nfoot")
_BASIS_ALIAS = {"at": ("nt", -1.0)}


def _coef_matrix() -> np.ndarray:
    coef = np.zeros((2 * len(_MUSCLE_POINTS), len(_BASIS) + 1))  # (origin, insertion) per muscle; + the unused
    # normal of uheel
    for i, pt in enumerate(pt for pair in _MUSCLE_POINTS for pt in pair):
        for name, v in pt.items():
            name, sign = _BASIS_ALIAS.get(name, (name, 1.0))
            coef[i, _BASIS.index(name)] += sign * v
    return coef


_MUSCLE_COEF = _coef_matrix()  # (16 points: 8 muscles x 2, 15 basis vectors)
_MUSCLE_COEF.setflags(write=False)


def _selectors() -> tuple[np.ndarray, np.ndarray]:
    """Matrices (2 legs, 5, 10) taking the (10, 2) stick points to each leg's 5 basis points (hip, knee, ankle,
    heel, toe) and 5 direction vectors (hip→CM, hip→knee, knee→ankle, ankle→toe, heel→ankle)."""
    sel_p = np.zeros((2, 5, 10))
    sel_d = np.zeros((2, 5, 10))
    for leg, k in ((0, 2), (1, 6)):  # stick indices of RKnee and LKnee
        knee, ankle, heel, toe = k, k + 1, k + 2, k + 3
        for row, col in enumerate((1, knee, ankle, heel, toe)):
            sel_p[leg, row, col] = 1.0
        for row, (to, frm) in enumerate(((0, 1), (knee, 1), (ankle, knee), (toe, ankle), (ankle, heel))):
            sel_d[leg, row, to] += 1.0
            sel_d[leg, row, frm] -= 1.0
    sel_p.setflags(write=False)
    sel_d.setflags(write=False)
    return sel_p, sel_d


_SEL_POINTS, _SEL_DIRS = _selectors()
_CCW = np.array([-1.0, 1.0])


def muscle_attachments(stick: np.ndarray) -> np.ndarray:
    """Approximate origin and insertion (m) of all 16 muscles, (16, 2, 2) in ``layout.MUSCLE_NAMES`` order.

    ``stick`` is the (20,) stick output. The points are drawing aids (a few cm off the limb lines), not the model's
    muscle paths.
    """
    p = np.asarray(stick, dtype=np.float64).reshape(layout.NSTICK, 2)
    d = _SEL_DIRS @ p  # (2 legs, 5, 2)
    n = np.sqrt(np.einsum("lik,lik->li", d, d))
    u = d / np.maximum(n, 1e-9)[..., None]  # a zero-length segment gives zero offsets
    basis = np.concatenate([_SEL_POINTS @ p, u, u[..., ::-1] * _CCW], axis=1)  # (2, 15, 2)
    return (_MUSCLE_COEF @ basis).reshape(layout.NMUS, 2, 2)


# ---- the renderer -------------------------------------------------------------------------------------------------

_RAMP_RGB = [tuple(int(v) for v in c) for c in _RAMP]  # the ramp as Pillow colours


class StickFigureRenderer:
    """Draws gait2de stick output as RGB frames (Pillow); ``show`` displays them in a matplotlib window.

    Args:
        width: frame width (pixels, int, 64..8192).
        height: frame height (pixels, int, 64..8192).
        view: world window ``((x_min, x_max), (y_min, y_max))`` (m), each range increasing; fitted into the frame
            without distortion, centred.
        follow: move the window with the hip's x (the x range is then relative to the hip); default False.

    The settings are kept, validated and frozen, in ``self.config`` (a :class:`RenderConfig`). Nothing is opened at
    construction: the matplotlib window (if any) is created by the first :meth:`show` and destroyed by
    :meth:`close` (idempotent). One instance is not thread-safe.
    """

    def __init__(
        self,
        width: int = 480,
        height: int = 480,
        view: tuple[tuple[float, float], tuple[float, float]] = DEFAULT_VIEW,
        *,
        follow: bool = False,
    ):
        self.config = cfg = RenderConfig(width=width, height=height, view=view, follow=follow)
        self._s = s = cfg.scale
        (x0, x1), (y0, y1) = cfg.view
        self._cx_view = 0.5 * (x0 + x1)
        # pixel = (ox + x s, oy - y s), with ox depending on the window's x centre
        self._oy = 0.5 * cfg.height + 0.5 * (y0 + y1) * s
        k = SUPERSAMPLE
        base = Image.new("RGB", (cfg.width * k, cfg.height * k), BACKGROUND)
        ImageDraw.Draw(base).rectangle((0, self._oy * k, cfg.width * k, cfg.height * k), fill=GROUND_FILL)  # y < 0
        self._base = base  # background without the ground line and ticks (they scroll when following)
        self._static: Image.Image | None = None
        if not cfg.follow:
            c = _Canvas(cfg.width, cfg.height, base)
            self._draw_ground(c, self._ox(self._cx_view))
            self._static = c.img
        self._fig: Any = None  # the 'human' window (matplotlib figure), image artist and pyplot module
        self._im: Any = None
        self._plt: Any = None

    def __repr__(self) -> str:
        c = self.config
        return f"StickFigureRenderer(width={c.width}, height={c.height}, view={c.view}, follow={c.follow})"

    def _ox(self, cx: float) -> float:
        return 0.5 * self.config.width - cx * self._s

    def world_to_pixel(self, points: np.ndarray, *, hip_x: float = 0.0) -> np.ndarray:
        """Pixel coordinates (column, row; floats, pixel centres at +0.5) of world ``points`` (..., 2) in metres.

        ``hip_x`` (m) matters only with ``follow=True``, where the window is centred relative to the hip.
        """
        pts = np.asarray(points, dtype=np.float64)
        cx = self._cx_view + (float(hip_x) if self.config.follow else 0.0)
        out = np.empty(pts.shape)
        out[..., 0] = self._ox(cx) + pts[..., 0] * self._s
        out[..., 1] = self._oy - pts[..., 1] * self._s
        return out

    def _px(self, metres: float) -> float:
        return max(metres * self._s, MIN_RADIUS_PX)

    def _draw_ground(self, c: _Canvas, ox: float) -> None:
        s, w, oy = self._s, self.config.width, self._oy
        c.capsule(-2.0, oy, w + 2.0, oy, self._px(GROUND_RADIUS), GROUND_LINE)
        k0 = math.floor(-ox / s / GROUND_TICK_SPACING) - 1
        k1 = math.ceil((w - ox) / s / GROUND_TICK_SPACING) + 1
        ty = oy + GROUND_TICK_LENGTH * s
        for k in range(k0, k1 + 1):
            x = ox + k * GROUND_TICK_SPACING * s
            if -5.0 < x < w + 5.0:
                c.capsule(x, oy, x, ty, self._px(0.6 * GROUND_RADIUS), GROUND_LINE)

    def render(self, stick: np.ndarray, activations: np.ndarray, *, text: str | None = None) -> np.ndarray:
        """One frame.

        Args:
            stick: (20,) x, y (m) of TrunkCM, Hip, RKnee, RAnkle, RHeel, RToe, LKnee, LAnkle, LHeel, LToe (the
                model's stick output, ``layout.STICK_NAMES`` order, as x0, y0, x1, y1, ...). Must be finite.
            activations: (16,) muscle activations (normalised) in ``layout.MUSCLE_NAMES`` order; clipped to
                [0, 1] for drawing. Must be finite.
            text: optional overlay at the top left, on a background-coloured box, in Pillow's default font scaled to
                the frame (``\\n`` starts a new line; clipped at the frame's edge).

        Returns:
            A new (height, width, 3) uint8 RGB array.
        """
        p = np.asarray(stick, dtype=np.float64)
        if p.shape != (_NSTICK_XY,):
            raise ValueError(
                f"stick: expected shape ({_NSTICK_XY},) (x, y of {layout.NSTICK} points, m), got {p.shape}"
            )
        if not np.all(np.isfinite(p)):
            bad = np.flatnonzero(~np.isfinite(p)).tolist()
            raise ValueError(f"stick: non-finite coordinates at indices {bad}")
        act = np.asarray(activations, dtype=np.float64)
        if act.shape != (layout.NMUS,):
            raise ValueError(f"activations: expected shape ({layout.NMUS},), got {act.shape}")
        if not np.all(np.isfinite(act)):
            bad = np.flatnonzero(~np.isfinite(act)).tolist()
            raise ValueError(f"activations: non-finite values at indices {bad}")
        if text is not None and not isinstance(text, str):
            raise ValueError(f"text: expected a str or None, got {type(text).__name__}")
        act = np.clip(act, 0.0, 1.0)

        s, oy = self._s, self._oy
        cfg = self.config
        if cfg.follow:
            ox = self._ox(float(p[2]) + self._cx_view)
            R = _Canvas(cfg.width, cfg.height, self._base)
            self._draw_ground(R, ox)
        else:
            ox = self._ox(self._cx_view)
            assert self._static is not None
            R = _Canvas(cfg.width, cfg.height, self._static)

        pts = p.reshape(10, 2)
        pix = np.empty((10, 2))
        pix[:, 0] = ox + pts[:, 0] * s
        pix[:, 1] = oy - pts[:, 1] * s
        P = pix.tolist()
        (hx, hy) = P[1]
        mus = muscle_attachments(p)
        mus_pix = np.empty_like(mus)
        mus_pix[..., 0] = ox + mus[..., 0] * s
        mus_pix[..., 1] = oy - mus[..., 1] * s
        M = mus_pix.tolist()
        levels = np.rint(act * (_RAMP_LEVELS - 1)).astype(np.intp)
        radii = np.maximum((MUSCLE_RADIUS[0] + (MUSCLE_RADIUS[1] - MUSCLE_RADIUS[0]) * act) * s, MIN_RADIUS_PX)
        rl, rdot = self._px(LIMB_RADIUS), self._px(JOINT_DOT_RADIUS)

        def leg(i0: int, colour: tuple) -> None:
            (kx, ky), (ax, ay) = P[i0], P[i0 + 1]
            R.polygon(pix[i0 + 1 : i0 + 4], colour)  # ankle, heel, toe
            R.capsule(hx, hy, kx, ky, rl, colour)
            R.capsule(kx, ky, ax, ay, rl, colour)

        def muscles(m0: int, alpha: float) -> None:
            for k in sorted(range(m0, m0 + 8), key=lambda i: act[i]):  # stable: most active drawn last (on top)
                (x0, y0), (x1, y1) = M[k]
                R.line(x0, y0, x1, y1, float(radii[k]), _RAMP_RGB[int(levels[k])], alpha)

        def dots(i0: int) -> None:
            for x, y in P[i0 : i0 + 2]:  # knee, ankle
                R.disc(x, y, rdot, JOINT_DOT)

        # back to front: left leg, trunk and head, right leg
        leg(6, LEFT_LEG)
        muscles(8, LEFT_MUSCLE_ALPHA)
        dots(6)
        cm = pts[0]
        hip = pts[1]
        axis = cm - hip
        length = float(np.hypot(*axis))
        u = axis / length if length > 1e-9 else np.array([0.0, 1.0])
        top = hip + TRUNK_EXTENT * axis
        head = top + (HEAD_GAP + HEAD_RADIUS) * u
        tx, ty = ox + top[0] * s, oy - top[1] * s
        R.capsule(hx, hy, tx, ty, self._px(TRUNK_RADIUS), TRUNK_COLOUR)
        R.disc(ox + head[0] * s, oy - head[1] * s, self._px(HEAD_RADIUS), TRUNK_COLOUR)
        leg(2, RIGHT_LEG)
        muscles(0, 1.0)
        dots(2)
        R.disc(hx, hy, self._px(HIP_RADIUS), TRUNK_COLOUR)
        R.disc(hx, hy, self._px(1.3 * JOINT_DOT_RADIUS), JOINT_DOT)

        if text:
            size = max(8, min(cfg.width, cfg.height) // 32)
            margin = size // 3 + 2
            R.text(margin, margin, text, size, TEXT_COLOUR, BACKGROUND)
        return R.frame()

    # -- 'human' mode
    def show(self, frame: np.ndarray) -> None:
        """Display ``frame`` ((H, W, 3) uint8) in a matplotlib window, created on first use and updated after.

        Raises:
            gymnasium.error.DependencyNotInstalled: matplotlib is not installed.
            RuntimeError: matplotlib has no interactive backend here (e.g. no display: backend 'agg').
        """
        f = np.asarray(frame)
        if f.ndim != 3 or f.shape[2] != 3 or f.dtype != np.uint8:
            raise ValueError(f"frame: expected an (H, W, 3) uint8 array, got shape {f.shape}, dtype {f.dtype}")
        plt = _import_pyplot()
        self._plt = plt
        if self._fig is None or not plt.fignum_exists(self._fig.number):
            label = f"nms_gym {next(_WINDOW_IDS)}"  # one window per renderer
            self._fig = plt.figure(label, figsize=(f.shape[1] / 100, f.shape[0] / 100), dpi=100)
            ax = self._fig.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_axis_off()
            self._im = ax.imshow(f, interpolation="nearest")
            plt.show(block=False)
        else:
            self._im.set_data(f)
            self._fig.canvas.draw_idle()
        plt.pause(1e-3)

    def close(self) -> None:
        """Close the window opened by :meth:`show`, if any. Safe to call more than once."""
        fig, plt = self._fig, self._plt
        self._fig = self._im = self._plt = None
        if fig is not None and plt is not None:
            plt.close(fig)

    def __enter__(self) -> StickFigureRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_WINDOW_IDS = itertools.count(1)
_NON_INTERACTIVE_BACKENDS = frozenset({"agg", "cairo", "pdf", "pgf", "ps", "svg", "template"})


def _import_pyplot() -> Any:
    """matplotlib.pyplot, or a clear error when a 'human' window cannot be opened here."""
    try:
        import matplotlib
        import matplotlib.pyplot as plt
    except ImportError as e:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            "render_mode='human' needs matplotlib, which is not installed: pip install 'nms_gym[plot]'"
        ) from e
    backend = str(matplotlib.get_backend()).lower()
    if backend in _NON_INTERACTIVE_BACKENDS:
        display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        where = f"DISPLAY={display!r}" if display else "no DISPLAY/WAYLAND_DISPLAY set"
        raise RuntimeError(
            f"render_mode='human' needs an interactive matplotlib backend and a display, but matplotlib's backend "
            f"is {backend!r} ({where}); use render_mode='rgb_array' when headless, or set MPLBACKEND (e.g. TkAgg, "
            f"QtAgg) where a display is available"
        )
    return plt
