"""Per-environment signals that perturb the closed loop below the descending command.

The descending command itself (i_inj, σs, α_MLR, θ_MLR per CPG) is passed separately; impairments that act on
it (hypokinesia, freezing, festination, variability) modify that array. Impairments that act between the
motoneurons and the muscles, or on the sensory path, write into a :class:`LoopModifiers`, which the compiled
closed loop reads every substep. All arrays have a leading batch axis of ``n`` environments; a single env
uses ``n = 1``. The neutral values (gain 1, everything else 0) leave the loop exactly as without modifiers.

Excitation of muscle ``i`` at time ``t`` (before the final clip to [0, 1])::

    u_i = mn_gain_i * (sum of the MN outputs mapped to muscle i) + u_tonic_i
          + tremor_amp_i * sin(2 pi tremor_freq t + tremor_phase_i)
"""

from __future__ import annotations

import numpy as np
from numba.experimental import structref

from .._structs import KernelStruct, StructType, declare_struct
from ..body import layout


@structref.register
class LoopModifiersType(StructType):
    """numba type of :class:`LoopModifiers`."""


@declare_struct(LoopModifiersType)
class LoopModifiers(KernelStruct):
    """Mutable per-env perturbation arrays (a :class:`~nms_gym._structs.KernelStruct`; the env owns one and resets it
    each step; the fields are never rebound, the compiled loop reads them in place).

    Attributes:
        mn_gain: (n, 16) multiplies the MN-derived excitation of each muscle (normalised, 1 = healthy).
        u_tonic: (n, 16) tonic excitation added to each muscle (normalised excitation units, 0 = healthy).
        tremor_amp: (n, 16) amplitude of an additive sinusoidal excitation (normalised units, 0 = none).
        tremor_freq: (n,) its frequency (Hz).
        tremor_phase: (n, 16) its phase per muscle (rad); flexor 0 and extensor π gives antiphase bursts.
        sensor_delay: (n,) int64 delay of the joint angle seen by the sensory neurons, in integrator substeps.
        aid_gain: (n,) gain on the body's equilibrium aid (:mod:`nms_gym.body.aid`; 1 = the aid as the network
            packs it, 0 = none): a task's per-episode aid level, not an impairment, so :meth:`reset` leaves it.
    """

    _fields = ("mn_gain", "u_tonic", "tremor_amp", "tremor_freq", "tremor_phase", "sensor_delay", "aid_gain")

    @classmethod
    def neutral(cls, n: int) -> LoopModifiers:
        """Neutral modifiers for ``n`` environments."""
        if not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n: expected a positive number of environments, got {n!r}")
        nu = layout.NMUS
        return cls(np.ones((n, nu)), np.zeros((n, nu)), np.zeros((n, nu)), np.zeros(n), np.zeros((n, nu)),
                   np.zeros(n, dtype=np.int64), np.ones(n))  # fmt: skip

    @property
    def n(self) -> int:
        """Number of environments."""
        return self.mn_gain.shape[0]

    def rows(self, rows: np.ndarray) -> LoopModifiers:
        """A copy holding only the given rows (C-contiguous)."""
        return LoopModifiers(*(np.ascontiguousarray(a[rows]) for a in self))

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Return the selected envs (all if ``mask`` is None) to the neutral values (``aid_gain`` stays)."""
        sel = slice(None) if mask is None else mask
        self.mn_gain[sel] = 1.0
        self.u_tonic[sel] = 0.0
        self.tremor_amp[sel] = 0.0
        self.tremor_freq[sel] = 0.0
        self.tremor_phase[sel] = 0.0
        self.sensor_delay[sel] = 0
