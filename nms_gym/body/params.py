"""gait2de parameters as frozen dataclasses, loaded strictly from ``gait2de.toml``.

``Gait2deParams.default()`` is the original model. Every field can be overridden programmatically, which is how
impairments scale muscle strength or passive stiffness::

    p = Gait2deParams.default().override({"muscles.R_Glutei.fmax": 2400.0, "joints.k1_linear": 1.4})
    p = Gait2deParams.default().scale_muscles("fmax", {"R_Iliopsoas": 0.8, "R_Glutei": 0.8})

``pack()`` flattens the parameters into the one float64 vector that the compiled kernels read.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .._config import ConfigError, from_mapping, read_toml, to_dict
from . import layout


def _check_positive(obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        if not (math.isfinite(v) and v > 0):
            raise ConfigError(f"{type(obj).__name__}.{n}: must be a finite positive number, got {v!r}")


def _check_finite(obj: Any) -> None:
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, float) and not math.isfinite(v):
            raise ConfigError(f"{type(obj).__name__}.{f.name}: must be finite, got {v!r}")


@dataclass(frozen=True)
class Segment:
    """A rigid segment: mass (kg), inertia about the CM (kg m²), CM position in the segment frame relative to
    the proximal joint (m), and length from the proximal to the distal joint (m; 0 where unused)."""

    mass: float
    inertia: float
    cm_x: float
    cm_y: float
    length: float

    def __post_init__(self) -> None:
        _check_finite(self)
        _check_positive(self, "mass", "inertia")


@dataclass(frozen=True)
class Segments:
    """The four segment types; thigh, shank and foot are shared by both legs."""

    trunk: Segment
    thigh: Segment
    shank: Segment
    foot: Segment


@dataclass(frozen=True)
class Contact:
    """Point contact model (heel and toe of each foot, plus six safety points). See gait2de.toml."""

    heel_x: float  # m
    toe_x: float  # m
    point_y: float  # m
    stiffness: float  # N/m^3
    damping: float  # s/m
    linear_term: float  # N/m
    friction: float  # dimensionless
    v0: float  # m/s

    def __post_init__(self) -> None:
        _check_finite(self)
        _check_positive(self, "v0")


@dataclass(frozen=True)
class Joints:
    """Passive joint moments: linear stiffness about q = 0, quadratic limit stiffness, damping, and ranges."""

    k1_linear: float  # N m/rad
    k2_limit: float  # N m/rad^2
    damping: float  # N m s/rad
    hip_min_deg: float
    hip_max_deg: float
    knee_min_deg: float
    knee_max_deg: float
    ankle_min_deg: float
    ankle_max_deg: float

    def __post_init__(self) -> None:
        _check_finite(self)
        for j in ("hip", "knee", "ankle"):
            if getattr(self, f"{j}_min_deg") >= getattr(self, f"{j}_max_deg"):
                raise ConfigError(f"Joints.{j}_min_deg must be below {j}_max_deg")

    @property
    def q_min(self) -> tuple[float, ...]:
        """Lower limits of R hip, knee, ankle, L hip, knee, ankle (rad)."""
        lo = tuple(math.radians(getattr(self, f"{j}_min_deg")) for j in ("hip", "knee", "ankle"))
        return lo + lo

    @property
    def q_max(self) -> tuple[float, ...]:
        """Upper limits of R hip, knee, ankle, L hip, knee, ankle (rad)."""
        hi = tuple(math.radians(getattr(self, f"{j}_max_deg")) for j in ("hip", "knee", "ankle"))
        return hi + hi


@dataclass(frozen=True)
class MuscleShared:
    """Muscle properties common to all 16 muscles (units in gait2de.toml)."""

    hill_a: float
    gmax: float
    vmax: float
    vmax_activation_k: float
    damping: float
    kpee: float
    umax: float
    see_linear: float
    pee_linear: float
    width: float
    t_act: float
    t_deact: float
    # the fibre's compressive element (not in gait2de: off by default, the original's vectors unchanged): below
    # compression_length (Lceopt) it resists shortening with compression_stiffness (compression_length - Lce)^2 Fmax
    fiber_compression: bool = False
    compression_length: float = 0.5
    compression_stiffness: float = 2.0

    def __post_init__(self) -> None:
        _check_finite(self)
        _check_positive(self, "hill_a", "vmax", "damping", "umax", "width", "t_act", "t_deact",
                        "compression_stiffness")  # fmt: skip
        if self.gmax <= 1.0:
            raise ConfigError(f"MuscleShared.gmax: must exceed 1, got {self.gmax!r}")
        if not isinstance(self.fiber_compression, bool):
            raise ConfigError(f"MuscleShared.fiber_compression: expected true or false, got {self.fiber_compression!r}")
        if not 0.0 < self.compression_length < 1.0:
            raise ConfigError(f"MuscleShared.compression_length: expected a length in (0, 1) Lceopt (below the "
                              f"optimum), got {self.compression_length!r}")  # fmt: skip


@dataclass(frozen=True)
class Muscle:
    """One muscle: Fmax (N), Lceopt (m), PEE slack (Lceopt units), SEE slack (m), L0 (m), moment arms (m)."""

    name: str
    fmax: float
    lceopt: float
    pee_slack: float
    see_slack: float
    L0: float
    d_hip: float
    d_knee: float
    d_ankle: float
    width_listed: float = float("nan")  # provenance only; overwritten by MuscleShared.width in the original

    def __post_init__(self) -> None:
        for f in ("fmax", "lceopt", "pee_slack", "see_slack", "L0", "d_hip", "d_knee", "d_ankle"):
            if not math.isfinite(getattr(self, f)):
                raise ConfigError(f"Muscle {self.name}.{f}: must be finite, got {getattr(self, f)!r}")
        _check_positive(self, "fmax", "lceopt", "see_slack")


@dataclass(frozen=True)
class Gait2deParams:
    """All gait2de parameters. ``muscles`` holds 16 entries in ``layout.MUSCLE_NAMES`` order (R then L)."""

    gravity: float
    segments: Segments
    contact: Contact
    joints: Joints
    muscle: MuscleShared
    muscles: tuple[Muscle, ...]

    def __post_init__(self) -> None:
        names = tuple(m.name for m in self.muscles)
        if names != layout.MUSCLE_NAMES:
            raise ConfigError(f"Gait2deParams.muscles: expected muscles {list(layout.MUSCLE_NAMES)}, got {list(names)}")
        if not math.isfinite(self.gravity):
            raise ConfigError("Gait2deParams.gravity: must be finite")

    @classmethod
    def from_toml(cls, path: str | Path) -> Gait2deParams:
        """Load a parameter file with the layout of the packaged ``gait2de.toml`` (8 right-side muscles)."""
        raw = read_toml(path)
        where = Path(path).name
        side = raw.get("muscles")
        if not isinstance(side, list):
            raise ConfigError(f"{where}: missing array of tables [[muscles]]")
        got = tuple(m.get("name") if isinstance(m, dict) else None for m in side)
        if got != layout.MUSCLES_PER_SIDE:
            want = list(layout.MUSCLES_PER_SIDE)
            raise ConfigError(f"{where}: [[muscles]] must list {want} in order, got {list(got)}")
        # the file lists the right side; the left side is identical (moment arms act on the left joints)
        raw = {**raw, "muscles": [{**m, "name": f"{s}_{m['name']}"} for s in ("R", "L") for m in side]}
        return from_mapping(cls, raw, where=where)

    @classmethod
    def default(cls) -> Gait2deParams:
        """The original gait2de parameters (packaged ``nms_gym/body/gait2de.toml``)."""
        return _default_params()

    @property
    def body_mass(self) -> float:
        """Total mass (kg): trunk + two thighs, shanks and feet (75 kg for the original)."""
        s = self.segments
        return s.trunk.mass + 2.0 * (s.thigh.mass + s.shank.mass + s.foot.mass)

    @property
    def body_weight(self) -> float:
        """Body weight (N): :attr:`body_mass` × gravity (735.8 N for the original)."""
        return self.body_mass * self.gravity

    def muscle_by_name(self, name: str) -> Muscle:
        """The muscle called ``name`` (e.g. ``"R_Glutei"``)."""
        return self.muscles[layout.muscle_index(name)]

    def override(self, changes: Mapping[str, Any]) -> Gait2deParams:
        """A copy with dotted-key changes, e.g. ``{"joints.k1_linear": 2.0, "muscles.R_Glutei.fmax": 2400.0}``.

        Unknown keys raise ``ConfigError`` naming the key; the result is validated like a loaded file.
        """
        data = to_dict(self)
        muscles = {m["name"]: m for m in data["muscles"]}
        for key, value in changes.items():
            parts = key.split(".")
            if parts[0] == "muscles":
                if (
                    len(parts) != 3
                    or parts[1] not in muscles
                    or parts[2] not in muscles[parts[1]]
                    or parts[2] == "name"
                ):
                    raise ConfigError(f"Gait2deParams: unknown key '{key}' (use 'muscles.<R_|L_name>.<field>')")
                muscles[parts[1]][parts[2]] = value
                continue
            node = data
            for part in parts[:-1]:
                if not isinstance(node, dict) or part not in node:
                    raise ConfigError(f"Gait2deParams: unknown key '{key}'")
                node = node[part]
            if not isinstance(node, dict) or parts[-1] not in node or isinstance(node[parts[-1]], dict | list):
                raise ConfigError(f"Gait2deParams: unknown key '{key}'")
            node[parts[-1]] = value
        return from_mapping(Gait2deParams, data, where="Gait2deParams.override")

    def scale_muscles(self, field: str, factors: Mapping[str, float]) -> Gait2deParams:
        """A copy with ``field`` of the named muscles multiplied by the given factors."""
        return self.override(
            {f"muscles.{n}.{field}": getattr(self.muscle_by_name(n), field) * f for n, f in factors.items()}
        )

    def pack(self) -> np.ndarray:
        """The flat float64 parameter vector read by the compiled kernels (:mod:`nms_gym.body.kernels`; index
        constants below)."""
        return _pack(self)


@functools.cache
def _default_params() -> Gait2deParams:
    with resources.as_file(resources.files("nms_gym.body") / "gait2de.toml") as path:
        return Gait2deParams.from_toml(path)


# ----------------------------------------------------------------------------------------------------------------
# Packing. Point table: every point is  hip + sum_k a[p,k] e1(phi_k) + b[p,k] e2(phi_k)  over the 7 segment
# angles phi = (trunk, R thigh, R shank, R foot, L thigh, L shank, L foot).
# Points: 0..6 the segment CMs (same order), 7 hip, 8 R knee, 9 R ankle, 10 R heel, 11 R toe,
# 12 L knee, 13 L ankle, 14 L heel, 15 L toe.
NSEG = 7
NPOINTS = 16
NSCAL = 64  # scalar block size
# scalar indices
S_G = 0
S_CK, S_CC, S_CLIN, S_MU, S_V0 = 1, 2, 3, 4, 5
S_K1, S_K2, S_B = 6, 7, 8
S_QMIN = 9  # 6 entries
S_QMAX = 15  # 6 entries
S_A, S_GMAX, S_VMAX, S_VK, S_DAMP, S_KPEE, S_SEELIN, S_PEELIN, S_W, S_TACT, S_TDEACT = range(21, 32)
S_MASS = 32  # 7 body masses
S_INER = 39  # 7 body inertias
S_FIXED = 46  # 1.0 = trunk held (set by Gait2de, not a file parameter)
S_TRUNK = 47  # 3 entries: held hip x (m), hip y (m), trunk angle (rad)
S_CONTACT = 50  # 1.0 = ground contact on (the original), 0.0 = no ground (set by Gait2de, not a file parameter)
S_CE_W = 51  # 1.0 = the integrator's W keeps the CE terms only even for a free body in contact (the W before
# ROS2-F, for comparison: tests and benchmarks set it in a copy of the packed parameters; 0.0 = ROS2-F, the default)
S_AID = 52  # 10 entries (nms_gym.body.aid.NAID): the equilibrium aid's packed block, set by Gait2de(aid=...), not a
# file parameter; all 0 = no aid (its level, the first entry, 0: the kernels skip the aid)
S_LCMIN, S_KCOMP = 62, 63  # the fibre's compressive element: its length (Lceopt; 0 = off) and stiffness
# muscle table (16 x NMCOL)
M_FMAX, M_LCEOPT, M_PEESLACK, M_SEESLACK, M_L0, M_KSEE = range(6)
M_D = 6  # 6 moment arms (R hip knee ankle L hip knee ankle)
NMCOL = 12
OFF_MUS = NSCAL
OFF_PA = OFF_MUS + layout.NMUS * NMCOL
OFF_PB = OFF_PA + NPOINTS * NSEG
NPACK = OFF_PB + NPOINTS * NSEG


def _pack(p: Gait2deParams) -> np.ndarray:
    v = np.zeros(NPACK)
    c, j, m = p.contact, p.joints, p.muscle
    v[S_G] = p.gravity
    v[S_CONTACT] = 1.0
    v[S_CK], v[S_CC], v[S_CLIN], v[S_MU], v[S_V0] = c.stiffness, c.damping, c.linear_term, c.friction, c.v0
    v[S_K1], v[S_K2], v[S_B] = j.k1_linear, j.k2_limit, j.damping
    v[S_QMIN : S_QMIN + 6] = j.q_min
    v[S_QMAX : S_QMAX + 6] = j.q_max
    v[S_A], v[S_GMAX], v[S_VMAX], v[S_VK], v[S_DAMP] = m.hill_a, m.gmax, m.vmax, m.vmax_activation_k, m.damping
    v[S_KPEE], v[S_SEELIN], v[S_PEELIN], v[S_W] = m.kpee, m.see_linear, m.pee_linear, m.width
    v[S_TACT], v[S_TDEACT] = m.t_act, m.t_deact
    v[S_LCMIN] = m.compression_length if m.fiber_compression else 0.0
    v[S_KCOMP] = m.compression_stiffness
    s = p.segments
    segs = (s.trunk, s.thigh, s.shank, s.foot, s.thigh, s.shank, s.foot)
    v[S_MASS : S_MASS + NSEG] = [g.mass for g in segs]
    v[S_INER : S_INER + NSEG] = [g.inertia for g in segs]

    mus = np.zeros((layout.NMUS, NMCOL))
    for i, mu in enumerate(p.muscles):
        mus[i, M_FMAX], mus[i, M_LCEOPT], mus[i, M_PEESLACK] = mu.fmax, mu.lceopt, mu.pee_slack
        mus[i, M_SEESLACK], mus[i, M_L0] = mu.see_slack, mu.L0
        mus[i, M_KSEE] = 1.0 / (m.umax * mu.see_slack) ** 2
        side = 0 if i < 8 else 3
        mus[i, M_D + side : M_D + side + 3] = (mu.d_hip, mu.d_knee, mu.d_ankle)
    v[OFF_MUS:OFF_PA] = mus.ravel()

    a = np.zeros((NPOINTS, NSEG))
    b = np.zeros((NPOINTS, NSEG))
    a[0, 0], b[0, 0] = s.trunk.cm_x, s.trunk.cm_y
    for side, (th, sh, ft) in enumerate(((1, 2, 3), (4, 5, 6))):
        knee, ankle, heel, toe = (8, 9, 10, 11) if side == 0 else (12, 13, 14, 15)
        a[th, th], b[th, th] = s.thigh.cm_x, s.thigh.cm_y
        for pt in (knee, sh, ankle, ft, heel, toe):
            b[pt, th] = -s.thigh.length
        a[sh, sh], b[sh, sh] = s.shank.cm_x, s.shank.cm_y
        for pt in (ankle, ft, heel, toe):
            b[pt, sh] = -s.shank.length
        a[ft, ft], b[ft, ft] = s.foot.cm_x, s.foot.cm_y
        a[heel, ft], b[heel, ft] = c.heel_x, c.point_y
        a[toe, ft], b[toe, ft] = c.toe_x, c.point_y
    v[OFF_PA:OFF_PB] = a.ravel()
    v[OFF_PB:] = b.ravel()
    return v
