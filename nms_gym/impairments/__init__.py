"""Parkinson's disease impairments as environment perturbations, and the named PD profiles.

>>> from nms_gym.impairments import ImpairmentTarget, build_impairments
>>> target = ImpairmentTarget(flexors=(0,), extensors=(1,), n_cpg=1, substep_dt=1e-3, control_dt=0.02)
>>> [imp.name for imp in build_impairments("moderate", target)]
['hypokinesia', 'rigidity', 'tremor', 'variability']

When the env is built it calls ``params = imp.body_params(params)``; per episode ``imp.reset(rng, n)``; per control
step, after resetting its :class:`~nms_gym.loop.modifiers.LoopModifiers` to neutral,
``imp.apply(t, command, mods, activity)``
for each impairment in order; ``imp.state_info()`` gives per-env values to log. See :mod:`.base` for the contract,
:mod:`.library` for the impairments and ``magnitudes.toml`` for their magnitudes and sources.
"""

from .base import (
    CALIBRATIONS,
    SEVERITIES,
    SIGMA_S_FLOOR,
    Impairment,
    ImpairmentTarget,
    Severity,
    add_tremor,
    clip_sigma_s,
    nominal_frequency_hz,
)
from .build import (
    IMPAIRMENT_NAMES,
    PROFILE_NAMES,
    ImpairmentSpec,
    Profile,
    build_impairments,
    describe,
    load_profile,
    make_impairment,
    profile_path,
)
from .library import (
    IMPAIRMENTS,
    Festination,
    Freezing,
    Hypokinesia,
    Rigidity,
    SensorDelay,
    Tremor,
    Variability,
    Weakness,
)

__all__ = [
    "CALIBRATIONS",
    "IMPAIRMENTS",
    "IMPAIRMENT_NAMES",
    "PROFILE_NAMES",
    "SEVERITIES",
    "SIGMA_S_FLOOR",
    "Festination",
    "Freezing",
    "Hypokinesia",
    "Impairment",
    "ImpairmentSpec",
    "ImpairmentTarget",
    "Profile",
    "Rigidity",
    "SensorDelay",
    "Severity",
    "Tremor",
    "Variability",
    "Weakness",
    "add_tremor",
    "build_impairments",
    "clip_sigma_s",
    "describe",
    "load_profile",
    "make_impairment",
    "nominal_frequency_hz",
    "profile_path",
]
