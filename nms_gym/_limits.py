"""Bounds on what one run may allocate: a recording that would exceed the limit is refused before it is allocated.

Every function that records a run into memory (:func:`nms_gym.studies.walking.simulate_walk`,
:func:`nms_gym.studies.paper.run_hip_swing`, :meth:`nms_gym.loop.ClosedLoop.simulate`, :func:`nms_gym.body.simulate`,
:func:`nms_gym.neural.simulate_cpg`, :func:`nms_gym.bg.simulate_bg`) computes the size of its recording from its
arguments first and calls :func:`check_recording`; above :func:`recording_limit` it raises
:class:`RecordingTooLarge` (a ``ValueError``) naming the argument and giving the estimate, so that a mistyped
duration fails at once instead of exhausting the machine. The envs' episode traces are bounded separately (their
tasks keep at most :data:`MAX_EPISODE_STEPS` steps).

The limit is :data:`DEFAULT_RECORDING_LIMIT_GB` GiB, or the environment variable ``NMS_GYM_MAX_RECORDING_GB``
(a positive number of GiB) where set. At the default 5-ms sample a walk records about 2.2 kB per sample (27 MB a
minute), so the default admits walks of about 80 minutes; record a longer one with a coarser ``sample_dt``.
"""

from __future__ import annotations

import math
import os

__all__ = [
    "DEFAULT_RECORDING_LIMIT_GB",
    "LIMIT_ENV_VAR",
    "MAX_EPISODE_STEPS",
    "RecordingTooLarge",
    "check_recording",
    "format_bytes",
    "recording_limit",
]

DEFAULT_RECORDING_LIMIT_GB = 2.0
"""GiB, the largest recording one run may allocate unless ``NMS_GYM_MAX_RECORDING_GB`` says otherwise [design]."""
LIMIT_ENV_VAR = "NMS_GYM_MAX_RECORDING_GB"
MAX_EPISODE_STEPS = 10_000_000
"""Control steps, the longest episode an env accepts (``episode_steps``): 28 h of simulated time at a 10-ms
control step, beyond any training or evaluation use; a larger value is a mistake, refused [design]."""


class RecordingTooLarge(ValueError):
    """A run whose recording would exceed :func:`recording_limit` (raised before anything is allocated)."""


def recording_limit() -> int:
    """Bytes, the current limit (module docstring)."""
    raw = os.environ.get(LIMIT_ENV_VAR)
    if raw is None or raw.strip() == "":
        return int(DEFAULT_RECORDING_LIMIT_GB * 1024**3)
    try:
        gb = float(raw)
    except ValueError:
        gb = math.nan
    if not (math.isfinite(gb) and gb > 0):
        raise ValueError(f"{LIMIT_ENV_VAR}: expected a positive number of GiB, got {raw!r}")
    return int(gb * 1024**3)


def format_bytes(n: float) -> str:
    """``n`` bytes as a short human-readable size (binary units)."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} PiB"  # pragma: no cover


def check_recording(where: str, argument: str, samples: float, bytes_per_sample: float, advice: str = "") -> None:
    """Refuse a recording of ``samples`` samples of ``bytes_per_sample`` bytes above :func:`recording_limit`.

    ``where`` names the function and ``argument`` the value that sets the length (``"duration_s = 1e9 s"``), both
    for the message; ``advice`` says how to record less."""
    need = float(samples) * float(bytes_per_sample)
    limit = recording_limit()
    if need > limit:
        raise RecordingTooLarge(
            f"{where}: {argument} would record {samples:.3g} samples, about {format_bytes(need)} "
            f"({format_bytes(bytes_per_sample)} each), above the {format_bytes(limit)} recording limit "
            f"(environment variable {LIMIT_ENV_VAR})" + (f"; {advice}" if advice else "")
        )
