"""Gait metrics of a recorded walking trajectory: foot events, spatiotemporal, kinematic and kinetic metrics.

Foundation layer (numpy only): the module knows nothing of the body model. It reads a :class:`GaitRecording` —
time, the ground reaction force (GRF) under each foot and, optionally, the six joint angles, the trunk position and
the body mass — and returns a :class:`GaitMetrics`. :meth:`GaitRecording.from_gait2de` reads the gait2de state and
GRF layouts (docs/notes/gait2de_model.md §1).

Conventions
-----------
* **Joint angles** (rad) in gait2de's signs (docs/notes/gait2de_model.md §2): hip + = flexion (thigh relative to
  trunk), knee + = hyperextension (so flexion is negative), ankle + = dorsiflexion; columns R hip, knee, ankle,
  L hip, knee, ankle. Reported angles are in degrees.
* **Contact** (per foot) uses the vertical force Fy with a two-level (Schmitt) rule, :class:`ContactRule`:
  a contact is a maximal interval in which Fy > ``off_bw`` × body weight (2 % BW) that reaches ``on_bw`` × BW
  (5 % BW) somewhere. Both event times are the crossings of the *lower* level, linearly interpolated between samples:
  **heel strike** (HS) = Fy rising through 2 % BW, **toe-off** (TO) = Fy falling through it. Force that
  chatters about the lower level without reaching the upper one makes no event (hysteresis). Then contacts
  separated by a gap shorter than ``min_swing_s`` (0.05 s) are merged (a bounce or a drop-out is not a swing), and
  contacts shorter than ``min_stance_s`` (0.10 s) are dropped (a scuff is not a stance). A contact cut by either
  end of the recording is *censored*: its cut end is no event. One cut by the start is kept (it gives a toe-off,
  no heel strike); one cut by the end is kept only if its recorded part already lasts ``min_stance_s`` (else its
  start could be a scuff's).
* **Sampling.** An event is located to within about one sample interval: the crossing is interpolated on the chord
  from the last unloaded sample to the first loaded one, which runs above a force that is zero until the contact and
  then rises steeply, so heel strikes come out early and toe-offs late. On a smooth synthetic gait, 200 Hz gives
  stance % to 0.05 % and double support to 0.1 %; 50 Hz (a control rate) biases stance by about +1 % and double
  support by about +2 %. Stride times are unaffected (the bias repeats each stride). Record the GRF at ≥ 200 Hz where
  these phases matter.
* A **stride** of a foot runs from one of its heel strikes to its next one; every metric below is averaged over all
  complete strides of both feet (each foot's strides with its own leg's angles and forces).
* **Body weight** BW = mass × 9.81 m/s²; without a mass, the time-mean of the total vertical GRF over the recording
  (equal to the weight over whole strides of a periodic gait, since the vertical momentum returns to its value).

Metrics (:data:`GAIT_METRIC_NAMES`)
-----------------------------------
* ``stride_time_s``: mean HS-to-HS time. ``stride_time_cv_pct``: its coefficient of variation, sample SD / mean ×
  100, per foot (≥ 2 strides), averaged over the feet.
* ``cadence_steps_per_min``: 120 / stride time (two steps per stride).
* ``stride_length_m``: mean trunk x displacement over a stride (trunk x linearly interpolated at the heel strikes);
  ``speed_m_s``: total displacement / total time over the strides. Both NaN without ``trunk_xy``.
* ``stance_pct``: (TO − HS) / stride time × 100 (the stride's own toe-off); ``swing_pct`` = 100 − stance_pct.
* ``double_support_pct``: time in the stride with both feet in contact / stride time × 100 (both double-support
  periods; for a symmetric gait 2 × stance % − 100).
* ``hip_rom_deg``, ``ankle_rom_deg``: max − min of the leg's angle over the stride. ``knee_peak_flexion_deg``: max of
  −knee over the stride. NaN without ``joint_angles``.
* ``grf_first_peak_bw``, ``grf_second_peak_bw``: maxima of Fy / BW in the first and second half (by time) of each
  complete stance (HS to TO), i.e. the two humps of the walking vertical GRF; averaged over the stances.
* ``corr_hip``, ``corr_knee``, ``corr_ankle``: Pearson correlation over 0–100 % of the gait cycle between the mean
  stride-normalised angle curve (:func:`normalise_cycles`, both legs' strides pooled) and a reference curve in the
  same sign convention (:func:`reference_curves` makes one from another recording). r measures shape only: it ignores
  offset and scale, but not sign (a clinical knee curve with flexion positive must be negated). NaN without a
  reference.
* ``n_strides`` (complete strides, both feet), ``too_short`` (fewer than :data:`MIN_STRIDES`: every metric is NaN),
  ``body_weight_n``.

Human values to compare with are in docs/notes/pd_and_validation.md §2 (stride time 1.08 ± 0.09 s, CV 1.94 %,
swing 35.3 %, speed 1.24 m/s, stride length 1.33 m, hip ROM 39–44°, Frenkel-Toledo et al. 2005).

Malformed input raises ``ValueError`` naming the field; an undefined metric is NaN, never an exception.
"""

from __future__ import annotations

import functools
import itertools
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "CONTACT_OFF_BW",
    "CONTACT_ON_BW",
    "GAIT_METRIC_NAMES",
    "GRAVITY_M_S2",
    "JOINTS",
    "MIN_STANCE_S",
    "MIN_STRIDES",
    "MIN_SWING_S",
    "N_CYCLE_POINTS",
    "ContactRule",
    "CycleCurves",
    "FootEvents",
    "GaitEvents",
    "GaitMetrics",
    "GaitRecording",
    "detect_events",
    "detect_foot_events",
    "gait_metrics",
    "gait_reference",
    "normalise_cycles",
    "push_off_and_landing",
    "reference_curves",
]

GRAVITY_M_S2 = 9.81
"""Gravity for body weight = mass × g (m/s²); gait2de's value (docs/notes/gait2de_model.md §3), so that a gait2de
recording's GRF in body weights is the model's own."""
CONTACT_OFF_BW = 0.02
"""Lower contact level, body weights: the event-timing level (HS = rising through it, TO = falling through it).
[design] force-plate practice uses fixed thresholds of about 10–50 N (≈ 1.5–7 % BW at 75 kg) [unverified]; 2 % BW
(14.7 N at 75 kg) lies above gait2de's swing-foot forces (its 1 N/m "−y" spring and grazing touches, < 0.6 % BW in
result21) and close to the true contact onset."""
CONTACT_ON_BW = 0.05
"""Upper contact level, body weights: a contact counts only if Fy reaches it (hysteresis). [design] 2.5 × the lower
level: noise of a few % BW about 2 % BW makes no event, a real stance (≥ 0.7 BW at mid-stance) always reaches it."""
MIN_SWING_S = 0.05
"""Shortest swing (s): contacts separated by less are merged (a heel-strike bounce, a force drop-out). [design]
well below the shortest walking swing (≈ 0.3 s at fast cadence, swing ≈ 35 % of a ≥ 0.9 s stride)."""
MIN_STANCE_S = 0.10
"""Shortest stance (s): shorter contacts are dropped (a scuff of the swinging foot). [design] below running stance
(≈ 0.2 s) and far below walking stance (≥ 0.5 s)."""
MIN_STRIDES = 2
"""Fewer complete strides (both feet together) make the recording ``too_short``: every metric is NaN. [design]"""
N_CYCLE_POINTS = 101
"""Points of a stride-normalised curve: 0, 1, …, 100 % of the gait cycle. [design] (clinical convention)"""
JOINTS = ("hip", "knee", "ankle")
"""Joint names, in the order of a leg's angle columns."""

GAIT_METRIC_NAMES: tuple[str, ...] = (
    "stride_time_s",
    "stride_time_cv_pct",
    "cadence_steps_per_min",
    "stride_length_m",
    "speed_m_s",
    "stance_pct",
    "swing_pct",
    "double_support_pct",
    "hip_rom_deg",
    "knee_peak_flexion_deg",
    "ankle_rom_deg",
    "grf_first_peak_bw",
    "grf_second_peak_bw",
    "corr_hip",
    "corr_knee",
    "corr_ankle",
    "n_strides",
    "too_short",
    "body_weight_n",
)
"""Keys of :meth:`GaitMetrics.as_dict`, in order (the fields of :class:`GaitMetrics`)."""

_GAIT2DE_Q_TRUNK_XY = slice(0, 2)  # gait2de state: hip joint x, y (m) (docs/notes/gait2de_model.md §1)
_GAIT2DE_Q_JOINTS = slice(3, 9)  # R hip, knee, ankle, L hip, knee, ankle (rad)
_GAIT2DE_GRF_RIGHT = [0, 1]  # gait2de grf output: R Fx, R Fy, R Mz, L Fx, L Fy, L Mz (N, N, N·m)
_GAIT2DE_GRF_LEFT = [3, 4]


# ----------------------------------------------------------------------------------------------------------------------
# the recording
# ----------------------------------------------------------------------------------------------------------------------


def _array(name: str, value: ArrayLike, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``value`` as a read-only float64 copy of exactly ``shape`` with finite samples, or ValueError naming ``name``."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected an array of numbers of shape {shape} ({what}); {exc}") from None
    if arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape} ({what}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise ValueError(f"{name}: non-finite value {float(arr[bad])} at index {bad if len(bad) > 1 else bad[0]}")
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class GaitRecording:
    """A recorded walking trajectory (SI units), validated and frozen at construction.

    Attributes:
        t: sample times (s), shape (n,), n ≥ 1, strictly increasing.
        grf_right: right-foot ground reaction force (N), shape (n, 2): horizontal Fx (+ forward), vertical Fy (+ up).
        grf_left: left-foot ground reaction force (N), shape (n, 2), the same columns.
        joint_angles: optional joint angles (rad), shape (n, 6): R hip, knee, ankle, L hip, knee, ankle, in gait2de's
            signs (hip + flexion, knee flexion negative, ankle + dorsiflexion).
        trunk_xy: optional trunk position (m), shape (n, 2): forward x, vertical y (gait2de: the hip joint, q1 and
            q2). Only x is used (stride length, speed).
        body_mass_kg: optional body mass (kg), > 0; without it the body weight is estimated from the GRF (see
            :attr:`body_weight_n`).

    Raises:
        ValueError: a wrong shape, a non-finite value, a non-increasing ``t`` or a non-positive mass; the message
            names the field and the expected shape.
    """

    t: np.ndarray
    grf_right: np.ndarray
    grf_left: np.ndarray
    joint_angles: np.ndarray | None = None
    trunk_xy: np.ndarray | None = None
    body_mass_kg: float | None = None

    def __post_init__(self) -> None:
        t = self.t
        if np.ndim(t) != 1 or np.size(t) < 1:
            raise ValueError(f"t: expected a 1-D array of sample times (s), at least 1 sample, got shape {np.shape(t)}")
        n = int(np.size(t))
        tt = _array("t", t, (n,), "sample times, s")
        if n >= 2 and not np.all(np.diff(tt) > 0.0):
            k = int(np.flatnonzero(np.diff(tt) <= 0.0)[0])
            raise ValueError(f"t: must be strictly increasing, got t[{k + 1}] = {tt[k + 1]} <= t[{k}] = {tt[k]}")
        set_ = object.__setattr__
        set_(self, "t", tt)
        for side in ("right", "left"):
            name = f"grf_{side}"
            set_(self, name, _array(name, getattr(self, name), (n, 2), f"n samples × [Fx, Fy] of the {side} foot, N"))
        if self.joint_angles is not None:
            what = "n samples × [R hip, knee, ankle, L hip, knee, ankle], rad"
            set_(self, "joint_angles", _array("joint_angles", self.joint_angles, (n, 6), what))
        if self.trunk_xy is not None:
            set_(self, "trunk_xy", _array("trunk_xy", self.trunk_xy, (n, 2), "n samples × [x, y] of the trunk, m"))
        if self.body_mass_kg is not None:
            try:
                m = float(self.body_mass_kg)
            except (TypeError, ValueError):
                raise ValueError(f"body_mass_kg: expected a positive number (kg), got {self.body_mass_kg!r}") from None
            if not (math.isfinite(m) and m > 0.0):
                raise ValueError(f"body_mass_kg: expected a finite positive number (kg), got {self.body_mass_kg!r}")
            set_(self, "body_mass_kg", m)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def body_weight_estimated(self) -> bool:
        """True when no mass was given and :attr:`body_weight_n` is estimated from the GRF."""
        return self.body_mass_kg is None

    @property
    def body_weight_n(self) -> float:
        """Body weight (N): mass × :data:`GRAVITY_M_S2`, or, without a mass, the time-mean (trapezoidal) of the total
        vertical GRF over the recording (NaN if that is not positive: no support, no events)."""
        if self.body_mass_kg is not None:
            return self.body_mass_kg * GRAVITY_M_S2
        fy = self.grf_right[:, 1] + self.grf_left[:, 1]
        if self.n == 1:
            w = float(fy[0])
        else:
            w = float(np.sum(0.5 * (fy[1:] + fy[:-1]) * np.diff(self.t)) / (self.t[-1] - self.t[0]))
        return w if w > 0.0 else math.nan

    @classmethod
    def from_gait2de(
        cls, t: ArrayLike, states: ArrayLike, grf: ArrayLike, *, body_mass_kg: float | None = None
    ) -> GaitRecording:
        """A recording from gait2de arrays (docs/notes/gait2de_model.md §1).

        Args:
            t: sample times (s), shape (n,).
            states: gait2de states, shape (n, k) with k ≥ 9 (q first: hip x, y, trunk angle, then the six joints;
                the full 50-state layout works).
            grf: gait2de's GRF output, shape (n, 6): R Fx, Fy, Mz, L Fx, Fy, Mz (the moments are unused).
            body_mass_kg: body mass (kg); gait2de's is 75 kg.
        """
        s = np.asarray(states, dtype=np.float64)
        g = np.asarray(grf, dtype=np.float64)
        n = int(np.size(t)) if np.ndim(t) == 1 else -1
        if s.ndim != 2 or s.shape[0] != n or s.shape[1] < 9:
            raise ValueError(f"states: expected shape (n, >=9) with n = len(t) = {n} (gait2de q first), got {s.shape}")
        if g.shape != (n, 6):
            raise ValueError(f"grf: expected shape (n, 6) = ({n}, 6) (R Fx, Fy, Mz, L Fx, Fy, Mz), got {g.shape}")
        return cls(
            t=np.asarray(t),
            grf_right=g[:, _GAIT2DE_GRF_RIGHT],
            grf_left=g[:, _GAIT2DE_GRF_LEFT],
            joint_angles=s[:, _GAIT2DE_Q_JOINTS],
            trunk_xy=s[:, _GAIT2DE_Q_TRUNK_XY],
            body_mass_kg=body_mass_kg,
        )


# ----------------------------------------------------------------------------------------------------------------------
# events
# ----------------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ContactRule:
    """The contact rule of the module docstring: two force levels (body weights) and two minimum durations (s)."""

    off_bw: float = CONTACT_OFF_BW
    on_bw: float = CONTACT_ON_BW
    min_swing_s: float = MIN_SWING_S
    min_stance_s: float = MIN_STANCE_S

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"ContactRule.{f.name}: expected a finite number >= 0, got {v!r}")
        if not 0.0 < self.off_bw < self.on_bw:
            raise ValueError(f"ContactRule: expected 0 < off_bw < on_bw, got {self.off_bw!r} and {self.on_bw!r}")


@dataclass(frozen=True, eq=False)
class FootEvents:
    """One foot's contacts, in time order.

    Attributes:
        contact_start: contact start times (s): the heel strikes, or ``t[0]`` for a contact cut by the start.
        contact_end: contact end times (s): the toe-offs, or ``t[-1]`` for a contact cut by the end.
        start_censored: True where the contact began before the recording (its start is no heel strike).
        end_censored: True where the contact lasts past the recording (its end is no toe-off).
    """

    contact_start: np.ndarray
    contact_end: np.ndarray
    start_censored: np.ndarray
    end_censored: np.ndarray

    @property
    def heel_strikes(self) -> np.ndarray:
        """Heel-strike times (s)."""
        return self.contact_start[~self.start_censored]

    @property
    def toe_offs(self) -> np.ndarray:
        """Toe-off times (s)."""
        return self.contact_end[~self.end_censored]

    @property
    def strides(self) -> np.ndarray:
        """Complete strides, shape (m, 3): heel strike, toe-off, next heel strike (s)."""
        k = np.flatnonzero(~self.start_censored[:-1])  # contact k+1 (k+1 >= 1) always starts inside the recording
        return np.stack([self.contact_start[k], self.contact_end[k], self.contact_start[k + 1]], axis=1)


@dataclass(frozen=True, eq=False)
class GaitEvents:
    """Both feet's events and the body weight their thresholds used."""

    right: FootEvents
    left: FootEvents
    body_weight_n: float


def _cross(t: np.ndarray, f: np.ndarray, k: int, level: float) -> float:
    """Time in [t[k], t[k+1]] at which the line through the two samples takes ``level``."""
    df = f[k + 1] - f[k]
    frac = 0.0 if df == 0.0 else min(1.0, max(0.0, (level - f[k]) / df))
    return float(t[k] + frac * (t[k + 1] - t[k]))


def detect_foot_events(
    t: ArrayLike, fy: ArrayLike, body_weight_n: float, rule: ContactRule | None = None
) -> FootEvents:
    """One foot's contacts from its vertical GRF (the rule of the module docstring).

    Args:
        t: sample times (s), 1-D, strictly increasing.
        fy: vertical GRF of the foot (N), same shape.
        body_weight_n: body weight (N) that scales the levels; NaN or ≤ 0 gives no contact.
        rule: the :class:`ContactRule` (default: 2 % / 5 % BW, 0.05 s swing, 0.10 s stance).

    Returns:
        The :class:`FootEvents` (empty arrays when there is no contact).
    """
    rule = ContactRule() if rule is None else rule
    tt = np.asarray(t, dtype=np.float64)
    f = np.asarray(fy, dtype=np.float64)
    if tt.ndim != 1 or f.shape != tt.shape:
        raise ValueError(f"fy: expected shape {tt.shape} like t, got {f.shape}")
    empty = np.empty(0)
    none = FootEvents(empty, empty, np.zeros(0, bool), np.zeros(0, bool))
    bw = float(body_weight_n)
    if not (math.isfinite(bw) and bw > 0.0) or tt.size == 0:
        return none
    low, high = rule.off_bw * bw, rule.on_bw * bw
    above = np.concatenate([[False], f > low, [False]])
    edges = np.diff(above.astype(np.int8))
    i0s, i1s = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)  # runs f[i0:i1] > low
    runs: list[list] = []  # [start, end, start_censored, end_censored]
    for i0, i1 in zip(i0s, i1s, strict=True):
        if np.max(f[i0:i1]) < high:
            continue  # never reached the upper level: chatter, no contact
        s_cens, e_cens = bool(i0 == 0), bool(i1 == tt.size)
        start = float(tt[0]) if s_cens else _cross(tt, f, i0 - 1, low)
        end = float(tt[-1]) if e_cens else _cross(tt, f, i1 - 1, low)
        if runs and start - runs[-1][1] < rule.min_swing_s:
            runs[-1][1], runs[-1][3] = end, e_cens  # a gap too short for a swing: the same contact
        else:
            runs.append([start, end, s_cens, e_cens])
    # a contact cut by the start makes no heel strike and is kept; one cut by the end must already be a stance
    runs = [r for r in runs if r[2] or r[1] - r[0] >= rule.min_stance_s]
    if not runs:
        return none
    a = list(zip(*runs, strict=True))
    return FootEvents(
        np.array(a[0], dtype=np.float64),
        np.array(a[1], dtype=np.float64),
        np.array(a[2], dtype=bool),
        np.array(a[3], dtype=bool),
    )


def detect_events(rec: GaitRecording, rule: ContactRule | None = None) -> GaitEvents:
    """Both feet's contacts of ``rec`` (levels scaled by its :attr:`GaitRecording.body_weight_n`)."""
    bw = rec.body_weight_n
    return GaitEvents(
        right=detect_foot_events(rec.t, rec.grf_right[:, 1], bw, rule),
        left=detect_foot_events(rec.t, rec.grf_left[:, 1], bw, rule),
        body_weight_n=bw,
    )


# ----------------------------------------------------------------------------------------------------------------------
# stride-normalised curves
# ----------------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CycleCurves:
    """Stride-normalised curves.

    Attributes:
        percent: the gait-cycle grid (%), shape (p,), 0 … 100 (0 = heel strike, 100 = the next one).
        cycles: one row per stride, shape (m, p) or (m, p, k) for a (n, k) signal.
        mean: mean over the strides, shape (p,) or (p, k); NaN with no stride.
        sd: sample SD (ddof = 1) over the strides, same shape; NaN with fewer than 2 strides.
    """

    percent: np.ndarray
    cycles: np.ndarray
    mean: np.ndarray
    sd: np.ndarray

    @property
    def n_cycles(self) -> int:
        """Number of strides."""
        return int(self.cycles.shape[0])


def normalise_cycles(
    t: ArrayLike, signal: ArrayLike, heel_strikes: ArrayLike, n_points: int = N_CYCLE_POINTS
) -> CycleCurves:
    """Cut ``signal`` into strides between successive ``heel_strikes`` and resample each on 0–100 % of the stride.

    Each stride [HS_i, HS_i+1] is sampled at HS_i + (p / 100)(HS_i+1 − HS_i) for the ``n_points`` equally spaced
    p in [0, 100], by linear interpolation between the samples. Strides not inside [t[0], t[-1]] are skipped.

    Args:
        t: sample times (s), 1-D, strictly increasing.
        signal: samples, shape (n,) or (n, k).
        heel_strikes: heel-strike times of one foot (s), increasing.
        n_points: points per stride, ≥ 2.

    Returns:
        The :class:`CycleCurves`.
    """
    tt = np.asarray(t, dtype=np.float64)
    x = np.asarray(signal, dtype=np.float64)
    hs = np.asarray(heel_strikes, dtype=np.float64).ravel()
    if tt.ndim != 1:
        raise ValueError(f"t: expected a 1-D array, got shape {tt.shape}")
    if x.ndim not in (1, 2) or x.shape[0] != tt.size:
        raise ValueError(f"signal: expected shape ({tt.size},) or ({tt.size}, k) like t, got {x.shape}")
    if int(n_points) != n_points or n_points < 2:
        raise ValueError(f"n_points: expected an integer >= 2, got {n_points!r}")
    if hs.size >= 2 and not np.all(np.diff(hs) > 0.0):
        raise ValueError("heel_strikes: expected strictly increasing times")
    n_points = int(n_points)
    pct = np.linspace(0.0, 100.0, n_points)
    cols = x[:, None] if x.ndim == 1 else x
    rows = []
    if tt.size >= 2:
        for a, b in itertools.pairwise(hs):
            if a < tt[0] or b > tt[-1]:
                continue
            tq = a + (pct / 100.0) * (b - a)
            rows.append(np.stack([np.interp(tq, tt, cols[:, j]) for j in range(cols.shape[1])], axis=1))
    cyc = np.array(rows) if rows else np.empty((0, n_points, cols.shape[1]))
    mean = np.full((n_points, cols.shape[1]), np.nan) if not rows else cyc.mean(axis=0)
    sd = np.full_like(mean, np.nan) if len(rows) < 2 else cyc.std(axis=0, ddof=1)
    if x.ndim == 1:
        cyc, mean, sd = cyc[:, :, 0], mean[:, 0], sd[:, 0]
    return CycleCurves(pct, cyc, mean, sd)


def _leg_curves(rec: GaitRecording, events: GaitEvents, n_points: int) -> dict[str, np.ndarray]:
    """Per joint, the (m, p) stride-normalised curves of both legs pooled (R strides first)."""
    if rec.joint_angles is None:
        raise ValueError("joint_angles: needed for joint curves, but the recording has none")
    out = {}
    for j, name in enumerate(JOINTS):
        parts = [
            normalise_cycles(rec.t, rec.joint_angles[:, col], foot.heel_strikes, n_points).cycles
            for foot, col in ((events.right, j), (events.left, 3 + j))
        ]
        out[name] = np.concatenate(parts, axis=0)
    return out


def reference_curves(
    rec: GaitRecording,
    *,
    events: GaitEvents | None = None,
    rule: ContactRule | None = None,
    n_points: int = N_CYCLE_POINTS,
) -> dict[str, np.ndarray]:
    """Mean stride-normalised joint curves of a recording, usable as the ``reference`` of :func:`gait_metrics`.

    Returns:
        ``{"hip": (p,), "knee": (p,), "ankle": (p,)}``: the mean angle (rad) over all strides of both legs at
        0 … 100 % of the cycle (NaN with no stride).

    Raises:
        ValueError: the recording has no ``joint_angles``.
    """
    ev = detect_events(rec, rule) if events is None else events
    curves = _leg_curves(rec, ev, n_points)
    return {k: (c.mean(axis=0) if c.shape[0] else np.full(n_points, np.nan)) for k, c in curves.items()}


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return math.nan
    da, db = a - a.mean(), b - b.mean()
    den = math.sqrt(float(np.dot(da, da)) * float(np.dot(db, db)))
    return float(np.dot(da, db) / den) if den > 0.0 else math.nan


def _reference(reference: Mapping[str, ArrayLike] | None, pct: np.ndarray) -> dict[str, np.ndarray]:
    """The reference curves resampled on ``pct`` (each given as equally spaced points over 0 … 100 %)."""
    if reference is None:
        return {}
    if not isinstance(reference, Mapping):
        raise ValueError(f"reference: expected a mapping of joint name to curve, got {type(reference).__name__}")
    unknown = sorted(set(reference) - set(JOINTS))
    if unknown:
        raise ValueError(f"reference: unknown joint {unknown[0]!r}; expected keys among {JOINTS}")
    out = {}
    for name, curve in reference.items():
        c = np.asarray(curve, dtype=np.float64)
        if c.ndim != 1 or c.size < 2:
            raise ValueError(f"reference[{name!r}]: expected a 1-D curve over 0–100 % with >= 2 points, got {c.shape}")
        if not np.all(np.isfinite(c)):
            bad = int(np.flatnonzero(~np.isfinite(c))[0])
            raise ValueError(f"reference[{name!r}]: non-finite value at index {bad}")
        out[name] = np.interp(pct, np.linspace(0.0, 100.0, c.size), c)
    return out


# ----------------------------------------------------------------------------------------------------------------------
# metrics
# ----------------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GaitMetrics:
    """The metrics of the module docstring (NaN where undefined; all NaN when ``too_short``)."""

    stride_time_s: float
    stride_time_cv_pct: float
    cadence_steps_per_min: float
    stride_length_m: float
    speed_m_s: float
    stance_pct: float
    swing_pct: float
    double_support_pct: float
    hip_rom_deg: float
    knee_peak_flexion_deg: float
    ankle_rom_deg: float
    grf_first_peak_bw: float
    grf_second_peak_bw: float
    corr_hip: float
    corr_knee: float
    corr_ankle: float
    n_strides: int
    too_short: bool
    body_weight_n: float

    def as_dict(self) -> dict[str, float]:
        """``{name: float}`` for :data:`GAIT_METRIC_NAMES` (``too_short`` as 1.0 / 0.0)."""
        return {name: float(getattr(self, name)) for name in GAIT_METRIC_NAMES}


def _overlap(a0: float, a1: float, starts: np.ndarray, ends: np.ndarray) -> float:
    """Total length of [a0, a1] ∩ the union of the disjoint intervals [starts_i, ends_i]."""
    return float(np.sum(np.clip(np.minimum(ends, a1) - np.maximum(starts, a0), 0.0, None)))


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else math.nan


def push_off_and_landing(rec: GaitRecording, ev: GaitEvents) -> dict[str, float]:
    """The ankle's plantarflexion at toe-off (``ankle_plantarflexion_toe_off_deg``, + = plantarflexed; gait2de's ankle
    angle is + for dorsiflexion) and the knee's flexion at heel strike (``knee_flexion_heel_strike_deg``, + = flexed;
    gait2de's knee angle is − for flexion), means over both feet's events; NaN without joint angles or events."""
    ankles, knees = [], []
    if rec.joint_angles is not None:
        for foot, side in ((ev.right, 0), (ev.left, 1)):
            ja = rec.joint_angles[:, 3 * side : 3 * side + 3]
            for to in foot.toe_offs:
                ankles.append(-np.degrees(np.interp(to, rec.t, ja[:, 2])))
            for hs in foot.heel_strikes:
                knees.append(-np.degrees(np.interp(hs, rec.t, ja[:, 1])))
    return {"ankle_plantarflexion_toe_off_deg": float(np.mean(ankles)) if ankles else math.nan,
            "knee_flexion_heel_strike_deg": float(np.mean(knees)) if knees else math.nan}  # fmt: skip


def gait_metrics(
    rec: GaitRecording,
    *,
    reference: Mapping[str, ArrayLike] | None = None,
    rule: ContactRule | None = None,
    events: GaitEvents | None = None,
    n_points: int = N_CYCLE_POINTS,
) -> GaitMetrics:
    """The gait metrics of a recording (definitions in the module docstring).

    Args:
        rec: the recording.
        reference: optional reference joint curves ``{"hip" | "knee" | "ankle": curve}`` (rad, gait2de signs), each
            equally spaced over 0 … 100 % of the cycle (any number ≥ 2 of points), e.g. from
            :func:`reference_curves`; a joint without one has ``corr_*`` NaN.
        rule: the contact rule (default :class:`ContactRule`).
        events: precomputed events of ``rec`` (default: :func:`detect_events` with ``rule``).
        n_points: points of the stride-normalised curves.

    Returns:
        The :class:`GaitMetrics`.
    """
    ev = detect_events(rec, rule) if events is None else events
    pct = np.linspace(0.0, 100.0, int(n_points))
    ref = _reference(reference, pct)
    feet = ((ev.right, ev.left, 0), (ev.left, ev.right, 1))
    n_strides = sum(foot.strides.shape[0] for foot, _, _ in feet)
    nan = math.nan
    values = dict.fromkeys(GAIT_METRIC_NAMES, nan)
    values.update(n_strides=n_strides, too_short=n_strides < MIN_STRIDES, body_weight_n=ev.body_weight_n)
    if n_strides < MIN_STRIDES:
        return GaitMetrics(**values)

    times, cvs, stance, ds, lengths = [], [], [], [], []
    hip, knee, ankle, first, second = [], [], [], [], []
    x = None if rec.trunk_xy is None else rec.trunk_xy[:, 0]
    for foot, other, side in feet:
        st = foot.strides
        if st.shape[0] >= 2:
            cvs.append(100.0 * float(np.std(st[:, 2] - st[:, 0], ddof=1) / np.mean(st[:, 2] - st[:, 0])))
        for hs, to, hs2 in st:
            times.append(hs2 - hs)
            stance.append(100.0 * (to - hs) / (hs2 - hs))
            ds.append(100.0 * _overlap(hs, to, other.contact_start, other.contact_end) / (hs2 - hs))
            if x is not None:
                lengths.append(float(np.interp(hs2, rec.t, x) - np.interp(hs, rec.t, x)))
            if rec.joint_angles is not None:
                inside = (rec.t > hs) & (rec.t < hs2)
                q = np.degrees(
                    np.vstack([np.interp([hs, hs2], rec.t, rec.joint_angles[:, 3 * side + j]) for j in range(3)]).T
                )
                q = np.vstack([q, np.degrees(rec.joint_angles[inside, 3 * side : 3 * side + 3])])
                hip.append(float(np.ptp(q[:, 0])))
                knee.append(float(np.max(-q[:, 1])))
                ankle.append(float(np.ptp(q[:, 2])))
        fy = (rec.grf_right if side == 0 else rec.grf_left)[:, 1] / ev.body_weight_n
        for hs, to, s_c, e_c in zip(
            foot.contact_start, foot.contact_end, foot.start_censored, foot.end_censored, strict=True
        ):
            if s_c or e_c:
                continue
            mid = 0.5 * (hs + to)
            a = fy[(rec.t >= hs) & (rec.t <= mid)]
            b = fy[(rec.t > mid) & (rec.t <= to)]
            if a.size and b.size:
                first.append(float(a.max()))
                second.append(float(b.max()))

    stride_time = _mean(times)
    values.update(
        stride_time_s=stride_time,
        stride_time_cv_pct=_mean(cvs),
        cadence_steps_per_min=120.0 / stride_time,
        stance_pct=_mean(stance),
        swing_pct=100.0 - _mean(stance),
        double_support_pct=_mean(ds),
        grf_first_peak_bw=_mean(first),
        grf_second_peak_bw=_mean(second),
    )
    if x is not None:
        values.update(stride_length_m=_mean(lengths), speed_m_s=float(np.sum(lengths) / np.sum(times)))
    if rec.joint_angles is not None:
        values.update(hip_rom_deg=_mean(hip), knee_peak_flexion_deg=_mean(knee), ankle_rom_deg=_mean(ankle))
        curves = _leg_curves(rec, ev, int(n_points))
        for name, r in ref.items():
            values[f"corr_{name}"] = _pearson(curves[name].mean(axis=0), r)
    return GaitMetrics(**values)


@functools.cache
def gait_reference() -> dict[str, np.ndarray]:
    """result21's mean joint curves over the gait cycle (``nms_gym/gait_reference.toml``; rad): the ``corr_*``
    reference of the walking metrics."""
    with resources.as_file(resources.files("nms_gym") / "gait_reference.toml") as path:
        raw = tomllib.loads(Path(path).read_text())
    return {k: np.array(raw[k], dtype=np.float64) for k in ("hip", "knee", "ankle")}
