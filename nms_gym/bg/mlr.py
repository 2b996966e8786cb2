"""The GPi → MLR map: how the basal-ganglia output sets the CPG's descending command.

The GPi/SNr inhibits the mesencephalic locomotor region (MLR) and the motor thalamus; less GPi output disinhibits
them. The map turns a GPi rate into the four values the CPG takes from its upper controller,
``[i_inj, sigma_s, alpha_MLR, theta_MLR]`` (see ``nms_gym/neural/cpg.toml`` ``[mlr]``)::

    g = (GPi + pattern_gain · A_β − gpi_ref) / gpi_scale     (excess inhibition of the MLR, 0 when healthy)
    command = clip(neutral + gain · g, [low, high])          (per component, the envs' action ranges)

``A_β = √(2 P_β)`` is the amplitude of the GPi's beta-band pattern (``P_β`` its online beta power,
:attr:`nms_gym.bg.BGCircuit.gpi_beta_power`): the readout is pattern-sensitive, so synchronised beta-rhythmic
inhibition of the MLR weighs more than the same mean rate delivered irregularly, and a stimulation that removes the
rhythm while keeping the pallidal mean (high-frequency DBS) restores movement.

With the defaults a healthy GPi (70 spikes/s) gives the paper's neutral command (0, 10, 1, 0); the raised GPi of
dopamine depletion lowers ``alpha_MLR`` (smaller movement: the PF gain scales the pattern's amplitude) and slightly
lowers ``sigma_s`` (slower rhythm), and the map passes the GPi's beta-band fluctuation straight into the command, as
variability. The map is pure and elementwise: no state, no filtering.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from nms_gym.bg.params import MLRMapParams

__all__ = ["mlr_command_from_gpi"]


def mlr_command_from_gpi(
    gpi_rates: ArrayLike, params: MLRMapParams | None = None, gpi_beta_power: ArrayLike | None = None
) -> np.ndarray:
    """Map GPi rates to the CPG's descending command.

    Args:
        gpi_rates: GPi rate(s) in spikes/s, any shape (…); pass the locomotor channel's GPi (channel 0 by the
            envs' convention), e.g. the per-step output of :meth:`nms_gym.bg.BGCircuit.step` ``[:, 0]``.
        params: the map's constants; None = :meth:`MLRMapParams.default` (``bg.toml`` ``[mlr_map]``).
        gpi_beta_power: the GPi's online beta power ((spikes/s)², broadcastable to ``gpi_rates``); None = 0 (no
            pattern term).

    Returns:
        float64 array of shape (…, 4): ``[i_inj, sigma_s, alpha_MLR, theta_MLR]`` per input element.

    Raises:
        ValueError: if a rate is not finite (or a beta power not finite and >= 0).
    """
    p = MLRMapParams.default() if params is None else params
    if not isinstance(p, MLRMapParams):
        raise TypeError(f"params: expected MLRMapParams, got {type(p).__name__}")
    g = np.asarray(gpi_rates, dtype=np.float64)
    if not np.all(np.isfinite(g)):
        raise ValueError("gpi_rates: values must be finite (spikes/s)")
    if gpi_beta_power is not None:
        b = np.asarray(gpi_beta_power, dtype=np.float64)
        if not np.all(np.isfinite(b) & (b >= 0.0)):
            raise ValueError("gpi_beta_power: values must be finite and >= 0 ((spikes/s)^2)")
        g = g + p.pattern_gain * np.sqrt(2.0 * b)
    x = ((g - p.gpi_ref) / p.gpi_scale)[..., None]
    return np.clip(p.neutral + p.gain * x, p.low, p.high)
