"""Level 1 of the seed paper's model: a firing-rate basal-ganglia circuit with a dopamine knob and STN stimulation.

Striatal D1 and D2 MSNs, GPe, STN, GPi/SNr and motor thalamus in N action channels, with transmission delays
(Nevado-Holgado, Terry & Bogacz 2010 for the STN–GPe loop; Gurney, Prescott & Redgrave 2001 for the channels and
the dopamine gains). Lower dopamine strengthens the STN–GPe loop until it oscillates in the beta band; 130-Hz STN
stimulation suppresses the oscillation; the GPi output sets the CPG's descending (MLR) command.

>>> from nms_gym.bg import BGParams, simulate_bg
>>> t, rates = simulate_bg(BGParams(dopamine=0.0), t_end=1.0, dt=0.0005)
>>> rates["STN"].shape
(2001, 2)

Rates are in spikes/s, times in s. See ``docs/bg/README.md`` for the equations, sources and validation.
"""

from nms_gym.bg.circuit import (
    RATE_NAMES,
    BGCircuit,
    BGDivergenceError,
    LinearStability,
    equilibrium,
    linear_stability,
    simulate_bg,
)
from nms_gym.bg.mlr import mlr_command_from_gpi
from nms_gym.bg.params import DBS, NUCLEI, BGParams, MLRMapParams

__all__ = [
    "DBS",
    "NUCLEI",
    "RATE_NAMES",
    "BGCircuit",
    "BGDivergenceError",
    "BGParams",
    "LinearStability",
    "MLRMapParams",
    "equilibrium",
    "linear_stability",
    "mlr_command_from_gpi",
    "simulate_bg",
]
