"""The gait2de state, input and output layout: the single place where orders are defined.

State ``x`` (50 entries, identical to the original gait2de)::

    x[0:9]    q      generalised coordinates: hip x (m), hip y (m), trunk angle (rad, absolute, + = counter-
                     clockwise = leaning backward), R hip, R knee, R ankle, L hip, L knee, L ankle (rad, each
                     relative to the proximal segment; hip + = flexion, knee + = hyperextension, so knee flexion
                     is negative, ankle + = dorsiflexion)
    x[9:18]   qdot   their time derivatives (m/s, rad/s)
    x[18:34]  Lce    contractile-element length of the 16 muscles, normalised by that muscle's Lceopt
    x[34:50]  a      active state of the 16 muscles (normalised, nominally 0..1)

Excitations ``u`` (16, normalised, not clipped) and muscles follow ``MUSCLE_NAMES``. Optional loads ``M`` (9):
force on the trunk centre of mass along ground X and Y (N), moment from the ground on the trunk (N m), and six
extra joint moments (N m) in ``JOINT_NAMES`` order.
"""

from __future__ import annotations

NDOF = 9
NMUS = 16
NSTATES = 2 * NDOF + 2 * NMUS
NJOINTS = 6
NSTICK = 10

Q = slice(0, 9)
QDOT = slice(9, 18)
LCE = slice(18, 34)
ACT = slice(34, 50)
TRUNK_Q = slice(0, 3)
TRUNK_QDOT = slice(9, 12)

DOF_NAMES = ("trunk_x", "trunk_y", "trunk_angle", "R_hip", "R_knee", "R_ankle", "L_hip", "L_knee", "L_ankle")
JOINT_NAMES = DOF_NAMES[3:]
MUSCLES_PER_SIDE = (
    "Iliopsoas",
    "Glutei",
    "Hamstrings",
    "Rectus",
    "Vasti",
    "Gastrocnemius",
    "Soleus",
    "TibialisAnterior",
)
MUSCLE_NAMES = tuple(f"{side}_{m}" for side in ("R", "L") for m in MUSCLES_PER_SIDE)
STICK_NAMES = ("TrunkCM", "Hip", "RKnee", "RAnkle", "RHeel", "RToe", "LKnee", "LAnkle", "LHeel", "LToe")
GRF_NAMES = ("R_Fx", "R_Fy", "R_Mz", "L_Fx", "L_Fy", "L_Mz")
LOAD_NAMES = ("trunk_Fx", "trunk_Fy", "trunk_Mz", *JOINT_NAMES)

STATE_NAMES = (
    *(f"q_{n}" for n in DOF_NAMES),
    *(f"qd_{n}" for n in DOF_NAMES),
    *(f"Lce_{n}" for n in MUSCLE_NAMES),
    *(f"a_{n}" for n in MUSCLE_NAMES),
)


def muscle_index(name: str) -> int:
    """Index of a muscle (e.g. ``"R_Iliopsoas"``) in u, Lce, a and the force output."""
    try:
        return MUSCLE_NAMES.index(name)
    except ValueError:
        raise ValueError(f"unknown muscle {name!r}; valid names are {list(MUSCLE_NAMES)}") from None


def dof_index(name: str) -> int:
    """Index of a generalised coordinate (e.g. ``"R_hip"``) in q."""
    try:
        return DOF_NAMES.index(name)
    except ValueError:
        raise ValueError(f"unknown DOF {name!r}; valid names are {list(DOF_NAMES)}") from None


def state_index(name: str) -> int:
    """Index of a state entry by name (``"q_R_hip"``, ``"Lce_R_Glutei"``, ``"a_L_Soleus"``...)."""
    try:
        return STATE_NAMES.index(name)
    except ValueError:
        raise ValueError(f"unknown state entry {name!r}; names look like 'q_R_hip' or 'Lce_R_Glutei'") from None
