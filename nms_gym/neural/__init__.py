"""Spinal neural controllers: the MLMP-CPG of Nassour et al. (2014) as used in the seed paper.

One CPG per joint: a flexor (F) and an extensor (E) Rowat–Selverston rhythm-generator half-centre, each driving a
pattern-formation (PF) neuron and a motoneuron (MN), with joint-limit sensory neurons (SN) feeding the MNs.

This package knows nothing of the body (it must not import ``nms_gym.body`` or gymnasium): the closed loop composes
its numba kernels (:mod:`nms_gym.neural.cpg`) with the body's in one integrator.

>>> from nms_gym.neural import CPGParams, simulate_cpg
>>> trace = simulate_cpg(CPGParams(), t_end=5.0, dt=0.001)
>>> trace.V_F.shape
(5001,)
"""

from nms_gym.neural.cpg import (
    N_CPG_STATES,
    N_LAYER_OUTPUTS,
    CPGTrace,
    cpg_derivative,
    cpg_layers,
    injected_currents,
    mlr_at,
    sensory,
    simulate_cpg,
)
from nms_gym.neural.params import N_PARAMS, CPGParams, MLRCommand

__all__ = [
    "N_CPG_STATES",
    "N_LAYER_OUTPUTS",
    "N_PARAMS",
    "CPGParams",
    "CPGTrace",
    "MLRCommand",
    "cpg_derivative",
    "cpg_layers",
    "injected_currents",
    "mlr_at",
    "sensory",
    "simulate_cpg",
]
