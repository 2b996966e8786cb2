"""Named PD profiles (``profiles/*.toml``) and :func:`build_impairments`, the one entry point of the env.

A profile file is plain data, loaded strictly (unknown keys are errors naming the key)::

    description = "what it contains and why"

    [[impairments]]
    name = "hypokinesia"        # one of IMPAIRMENT_NAMES
    severity = "moderate"       # mild | moderate | severe (default moderate)
    params = { alpha_factor = 0.7 }   # optional overrides of magnitudes.toml

``healthy.toml`` has ``impairments = []``. Impairments are applied in the listed order.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from .._config import ConfigError, from_mapping, read_toml
from .base import SEVERITIES, Impairment, ImpairmentTarget, Severity
from .library import IMPAIRMENTS

__all__ = [
    "IMPAIRMENT_NAMES",
    "PROFILE_NAMES",
    "ImpairmentSpec",
    "Profile",
    "build_impairments",
    "describe",
    "load_profile",
    "make_impairment",
    "profile_path",
]

IMPAIRMENT_NAMES: tuple[str, ...] = tuple(IMPAIRMENTS)
"""Names accepted by :func:`make_impairment` and in profile files."""

PROFILE_NAMES: tuple[str, ...] = (
    "healthy",
    "mild",
    "moderate",
    "severe",
    "tremor",
    "freezing",
    "rigidity",
    "hypokinesia",
)
"""The packaged profiles (``nms_gym/impairments/profiles/<name>.toml``, also reachable as ``configs/pd/``)."""


@dataclass(frozen=True)
class ImpairmentSpec:
    """One entry of a profile: impairment ``name``, ``severity`` and optional magnitude overrides ``params``."""

    name: str
    severity: Severity = "moderate"
    params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.name not in IMPAIRMENTS:
            raise ConfigError(f"unknown impairment {self.name!r}; valid are {list(IMPAIRMENT_NAMES)}")
        IMPAIRMENTS[self.name](self.severity, **self.params)  # validates the overrides now (names the bad key)


@dataclass(frozen=True)
class Profile:
    """A named combination of impairments."""

    description: str
    impairments: tuple[ImpairmentSpec, ...] = ()


def make_impairment(name: str, severity: Severity = "moderate", *, calibration: str = "", **params: Any) -> Impairment:
    """Construct the impairment ``name`` at ``severity`` with optional magnitude overrides (unbound), its magnitudes
    from ``magnitudes.toml`` and, if given, a network's calibration file (``calibrations/<calibration>.toml``).

    Raises:
        ValueError: unknown name (the message lists the valid ones) or severity; ``ConfigError`` for bad overrides.
    """
    try:
        cls = IMPAIRMENTS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown impairment {name!r}; valid are {list(IMPAIRMENT_NAMES)}") from None
    return cls(severity, calibration=calibration, **params)


def profile_path(name: str) -> Path:
    """Path of the packaged profile ``name``."""
    if name not in PROFILE_NAMES:
        raise ValueError(f"unknown profile {name!r}; valid are {list(PROFILE_NAMES)} (or a path to a .toml file)")
    ref = resources.files("nms_gym.impairments").joinpath("profiles", f"{name}.toml")
    return Path(str(ref))


def load_profile(name_or_path: str | Path) -> Profile:
    """Load a packaged profile by name, or any profile file by path.

    Raises:
        ValueError: unknown name (listing ``PROFILE_NAMES``); ``ConfigError`` (a ValueError) for a bad file, naming
            the offending key.
    """
    path = _as_profile_path(name_or_path)
    if path is None:
        raise ValueError(
            f"unknown profile {str(name_or_path)!r}; valid are {list(PROFILE_NAMES)} (or a path to a .toml file)"
        )
    return from_mapping(Profile, read_toml(path), where=path.name)


def _as_profile_path(spec: str | Path) -> Path | None:
    if isinstance(spec, str) and spec in PROFILE_NAMES:
        return profile_path(spec)
    p = Path(spec)
    if p.suffix == ".toml" or p.is_file():
        if not p.is_file():
            raise ValueError(f"profile file {str(p)!r} not found")
        return p
    return None


def _from_entry(entry: Any, calibration: str) -> Impairment:
    if isinstance(entry, Impairment):
        return entry
    if isinstance(entry, ImpairmentSpec):
        return make_impairment(entry.name, entry.severity, calibration=calibration, **entry.params)
    if isinstance(entry, str):
        name, colon, sev = entry.partition(":")
        if colon and not sev:
            raise ValueError(f"impairments: {entry!r} names no severity after ':'; write {name!r} (moderate) or "
                             f"'{name}:<severity>' with a severity of {list(SEVERITIES)}")  # fmt: skip
        if sev and sev not in SEVERITIES:
            raise ValueError(f"{entry!r}: unknown severity {sev!r}; valid are {list(SEVERITIES)}")
        return make_impairment(name, sev or "moderate", calibration=calibration)
    if isinstance(entry, Mapping):
        return _from_entry(from_mapping(ImpairmentSpec, entry, where="impairment entry"), calibration)
    raise TypeError(f"cannot build an impairment from {entry!r}")


def build_impairments(spec: str | Path | Profile | Sequence[Any] | None, target: ImpairmentTarget) -> list[Impairment]:
    """The impairments of ``spec``, bound to ``target``, in application order.

    Args:
        spec: ``None``, ``"healthy"`` or ``[]`` (no impairment); a profile name (``PROFILE_NAMES``); a path to a
            profile TOML; a :class:`Profile`; or a list whose items are impairment names (``"tremor"``, at moderate
            severity), ``"name:severity"`` strings (``"tremor:severe"``), mappings like profile entries
            (``{"name": "freezing", "severity": "severe", "params": {"trembling": False}}``),
            :class:`ImpairmentSpec` or :class:`Impairment` objects (bound to ``target`` in place; they keep the
            calibration they were made with).
        target: the muscles and time steps the impairments act on, and the network's magnitude calibration
            (``target.calibration``), which every impairment built here by name uses.

    Raises:
        ValueError: unknown profile or impairment name (the message lists the valid ones).
    """
    if not isinstance(target, ImpairmentTarget):
        raise TypeError(f"target must be an ImpairmentTarget, got {type(target).__name__}")
    if spec is None:
        return []
    if isinstance(spec, str | Path):
        spec = load_profile(spec)
    if isinstance(spec, Profile):
        entries: Sequence[Any] = spec.impairments
    elif isinstance(spec, Sequence):
        entries = spec
    else:
        raise TypeError(f"cannot build impairments from {spec!r}")
    imps = [_from_entry(e, target.calibration).bind(target) for e in entries]
    if len({id(i) for i in imps}) != len(imps):
        raise ValueError("the same Impairment object appears twice; create one object per entry")
    return imps


def describe(imps: Sequence[Impairment]) -> list[dict[str, Any]]:
    """A JSON-friendly record of impairments (name, severity, resolved magnitudes), e.g. for run metadata."""
    return [
        {"name": i.name, "severity": i.severity, "calibration": i.calibration, **dataclasses.asdict(i.magnitudes)}
        for i in imps
    ]
