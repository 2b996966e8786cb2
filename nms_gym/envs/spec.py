"""Action and observation specifications: one table each, from which the spaces, the mappings and the docstring
tables are built (no bound is typed twice)."""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
from gymnasium import spaces


@dataclass(frozen=True)
class ActionEntry:
    name: str
    unit: str
    low: float  # physical value at action -1
    high: float  # physical value at action +1
    source: str


ACTIONS: tuple[ActionEntry, ...] = (
    ActionEntry("i_inj", "1 (current units; +F, -E)", -4.0, 4.0,
                "cpg_model.md: the Hamker BG port drives the current factor in [-4, 4]; |i| >= 10 silences the cell"),
    ActionEntry("sigma_s", "1", 6.0, 25.0,
                "cpg_parameters.toml sigma_s_range: periods 1.91 s to 0.62 s; plateau (no rhythm) below ~4.3"),
    ActionEntry("alpha_MLR", "1", 0.0, 2.0,
                "PF gain; 0 deletes the rhythm at PF while RG runs on, 1 is the author's default"),
    ActionEntry("theta_MLR", "1 (V units)", -4.0, 4.0,
                "cpg_parameters.toml theta_MLR_range: PF duty cycle ~0.78 to ~0.22"),
)  # fmt: skip
ACTION_LOW = np.array([a.low for a in ACTIONS])
ACTION_HIGH = np.array([a.high for a in ACTIONS])


def action_space() -> spaces.Box:
    """``Box(-1, 1, (4,), float32)``."""
    return spaces.Box(-1.0, 1.0, (len(ACTIONS),), np.float32)


_ACTION_HALF_RANGE = 0.5 * (ACTION_HIGH - ACTION_LOW)
_ACTION_LOW = ACTION_LOW.copy()  # frozen copy for the compiled path


def to_physical(action: np.ndarray) -> np.ndarray:
    """Affine map of normalised actions (..., 4) in [-1, 1] (clipped) to physical commands (..., 4)."""
    a = np.clip(action, -1.0, 1.0)
    return ACTION_LOW + (a + 1.0) * _ACTION_HALF_RANGE


def to_normalised(command: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_physical` (no clipping)."""
    return 2.0 * (np.asarray(command) - ACTION_LOW) / (ACTION_HIGH - ACTION_LOW) - 1.0


@nb.njit(cache=True)
def clip_and_map(action: np.ndarray, clipped: np.ndarray, physical: np.ndarray) -> int:
    """The env's per-step action path for (n, 4) float64 rows: ``clipped`` = action clipped to [-1, 1] and
    ``physical`` = :func:`to_physical` of it, in place. Returns -1, or the first row holding a non-finite
    action (then nothing is written)."""
    n, m = action.shape
    for i in range(n):
        for j in range(m):
            if not np.isfinite(action[i, j]):
                return i
    for i in range(n):
        for j in range(m):
            a = min(max(action[i, j], -1.0), 1.0)
            clipped[i, j] = a
            physical[i, j] = _ACTION_LOW[j] + (a + 1.0) * _ACTION_HALF_RANGE[j]
    return -1


@dataclass(frozen=True)
class ObsEntry:
    name: str
    unit: str  # of the physical quantity
    scale: float  # observation = physical / scale, then clipped to [low, high]
    low: float
    high: float
    description: str


OBSERVATIONS: tuple[ObsEntry, ...] = (
    ObsEntry("hip_angle", "rad", np.pi, -1.0, 1.0, "driven hip angle / pi (+ = flexion)"),
    ObsEntry("knee_angle", "rad", np.pi, -1.0, 1.0, "driven knee angle / pi (+ = hyperextension, flexion < 0)"),
    ObsEntry("ankle_angle", "rad", np.pi, -1.0, 1.0, "driven ankle angle / pi (+ = dorsiflexion)"),
    ObsEntry("hip_speed", "rad/s", 10.0, -5.0, 5.0, "hip angular velocity / 10 rad/s"),
    ObsEntry("knee_speed", "rad/s", 10.0, -5.0, 5.0, "knee angular velocity / 10 rad/s"),
    ObsEntry("ankle_speed", "rad/s", 10.0, -5.0, 5.0, "ankle angular velocity / 10 rad/s"),
    ObsEntry("V_F", "1", 10.0, -3.0, 3.0, "flexor RG membrane potential / 10"),
    ObsEntry("q_F", "1", 100.0, -3.0, 3.0, "flexor RG slow current / 100"),
    ObsEntry("V_E", "1", 10.0, -3.0, 3.0, "extensor RG membrane potential / 10"),
    ObsEntry("q_E", "1", 100.0, -3.0, 3.0, "extensor RG slow current / 100"),
    ObsEntry("PF_F", "1", 1.0, 0.0, 1.0, "flexor pattern-formation output"),
    ObsEntry("PF_E", "1", 1.0, 0.0, 1.0, "extensor pattern-formation output"),
    ObsEntry("MN_F", "1", 1.0, 0.0, 1.0, "flexor motoneuron output (Iliopsoas excitation before impairments)"),
    ObsEntry("MN_E", "1", 1.0, 0.0, 1.0, "extensor motoneuron output (Glutei excitation before impairments)"),
    ObsEntry("act_flexor", "1", 1.0, 0.0, 1.0, "Iliopsoas active state a"),
    ObsEntry("act_extensor", "1", 1.0, 0.0, 1.0, "Glutei active state a"),
    ObsEntry("lce_flexor", "Lceopt", 1.0, 0.0, 3.0, "Iliopsoas CE length / Lceopt"),
    ObsEntry("lce_extensor", "Lceopt", 1.0, 0.0, 3.0, "Glutei CE length / Lceopt"),
    ObsEntry("force_flexor", "Fmax", 1.0, -0.1, 2.0, "Iliopsoas force / Fmax"),
    ObsEntry("force_extensor", "Fmax", 1.0, -0.1, 2.0, "Glutei force / Fmax"),
    ObsEntry("target_period", "s", 2.0, 0.0, 2.0, "target swing period / 2 s"),
    ObsEntry("target_amplitude", "rad", 1.0, 0.0, 2.0, "target peak-to-peak hip angle / 1 rad"),
    ObsEntry("period_estimate", "s", 2.0, 0.0, 2.0, "current period estimate / 2 s (0 while unknown)"),
    ObsEntry("amplitude_estimate", "rad", 1.0, 0.0, 2.0, "current peak-to-peak estimate / 1 rad"),
    ObsEntry("prev_i_inj", "1", 1.0, -1.0, 1.0, "previous normalised action: i_inj"),
    ObsEntry("prev_sigma_s", "1", 1.0, -1.0, 1.0, "previous normalised action: sigma_s"),
    ObsEntry("prev_alpha_MLR", "1", 1.0, -1.0, 1.0, "previous normalised action: alpha_MLR"),
    ObsEntry("prev_theta_MLR", "1", 1.0, -1.0, 1.0, "previous normalised action: theta_MLR"),
)
OBS_SCALE = np.array([o.scale for o in OBSERVATIONS])
OBS_LOW = np.array([o.low for o in OBSERVATIONS], dtype=np.float32)
OBS_HIGH = np.array([o.high for o in OBSERVATIONS], dtype=np.float32)
_OBS_SCALE = OBS_SCALE.copy()  # frozen copies for the compiled normalisation (float64)
_OBS_LOW = OBS_LOW.astype(np.float64)
_OBS_HIGH = OBS_HIGH.astype(np.float64)


def observation_space() -> spaces.Box:
    """Finite-bounded ``Box`` (float32) of ``len(OBSERVATIONS)`` normalised quantities."""
    return spaces.Box(OBS_LOW, OBS_HIGH, (len(OBSERVATIONS),), np.float32)


def normalise_observation(physical: np.ndarray) -> np.ndarray:
    """(..., n_obs) physical quantities (in the units above) → float32 observation within the bounds."""
    return np.clip(physical / OBS_SCALE, OBS_LOW, OBS_HIGH).astype(np.float32)


@nb.njit(cache=True)
def gather_observation(y, yidx, layers, forces, fidx, fmax, target, period_est, amp_est, prev_action, out):
    """Observation rows (n, n_obs), in ``OBSERVATIONS`` order, normalised into the float32 array ``out``.

    From the engine's state: ``y[:, yidx[0:10]]`` (driven-leg angles and speeds, RG states), ``layers[:, 0, 0:4]``
    (PF and MN outputs of the first CPG), ``y[:, yidx[10:14]]`` (activations and CE lengths of the driven
    muscles), ``forces[:, fidx] / fmax`` (forces / Fmax), the task's ``target`` (n, 2), ``period_est`` (NaN while
    unknown: observed as 0), ``amp_est`` and ``prev_action`` (n, 4). The same numbers as
    :func:`normalise_observation` of those quantities."""
    n = y.shape[0]
    row = np.empty(len(_OBS_SCALE))
    for i in range(n):
        for k in range(10):
            row[k] = y[i, yidx[k]]
        for k in range(4):
            row[10 + k] = layers[i, 0, k]
        for k in range(4):
            row[14 + k] = y[i, yidx[10 + k]]
        row[18] = forces[i, fidx[0]] / fmax[0]
        row[19] = forces[i, fidx[1]] / fmax[1]
        row[20] = target[i, 0]
        row[21] = target[i, 1]
        row[22] = period_est[i] if np.isfinite(period_est[i]) else 0.0
        row[23] = amp_est[i]
        for k in range(4):
            row[24 + k] = prev_action[i, k]
        for k in range(len(_OBS_SCALE)):
            v = row[k] / _OBS_SCALE[k]
            out[i, k] = np.float32(min(max(v, _OBS_LOW[k]), _OBS_HIGH[k]))


def markdown_tables() -> str:
    """The action and observation tables (for docs)."""
    lines = ["| index | action | unit | value at -1 | value at +1 |", "|---|---|---|---|---|"]
    lines += [f"| {i} | {a.name} | {a.unit} | {a.low:g} | {a.high:g} |" for i, a in enumerate(ACTIONS)]
    lines += ["", "| index | observation | physical unit | scale | bounds |", "|---|---|---|---|---|"]
    lines += [
        f"| {i} | {o.name} — {o.description} | {o.unit} | {o.scale:g} | [{o.low:g}, {o.high:g}] |"
        for i, o in enumerate(OBSERVATIONS)
    ]
    return "\n".join(lines)
