"""The closed loop: CPG → motoneurons → muscles → joint angle → sensory neurons → CPG.

Composes :mod:`nms_gym.neural` and :mod:`nms_gym.body`; neither knows of the other.
"""

from .closed_loop import ClosedLoop, LoopDiverged, LoopState, LoopTrace
from .config import CPGCoupling, LoopConfig, SideParams
from .modifiers import LoopModifiers

__all__ = [
    "CPGCoupling",
    "ClosedLoop",
    "LoopConfig",
    "LoopDiverged",
    "LoopModifiers",
    "LoopState",
    "LoopTrace",
    "SideParams",
]
