"""Prescribed excitation patterns for body-only simulations (demos, tests, benchmarks)."""

from __future__ import annotations

import math

import numpy as np

from . import layout

_ILIO = layout.muscle_index("R_Iliopsoas")
_GLUT = layout.muscle_index("R_Glutei")


def alternating_hip_swing(t: float, frequency: float = 1.0) -> np.ndarray:
    """The trunk-held hip swing excitation: R Iliopsoas gets the positive half of a sine of ``frequency`` (Hz),
    R Glutei the negative half; the other 14 muscles get 0. Returns the 16 excitations at time ``t`` (s)."""
    u = np.zeros(layout.NMUS)
    s = math.sin(2.0 * math.pi * frequency * t)
    u[_ILIO] = max(0.0, s)
    u[_GLUT] = max(0.0, -s)
    return u
