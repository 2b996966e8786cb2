"""The gait2de model object: validated, batched access to the compiled dynamics."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import kernels as K
from . import layout
from .aid import NAID, AidParams, pack_aid
from .params import S_AID, S_CONTACT, S_FIXED, S_TRUNK, Gait2deParams

_ONE_X = (layout.NSTATES,)
_ONE_U = (layout.NMUS,)


class DynamicsOutput(NamedTuple):
    """Outputs of :meth:`Gait2de.dynamics`, each with the leading shape of the inputs.

    Attributes:
        xdot: (..., 50) state derivative [qdot; qddot; dLce/dt in Lceopt/s; da/dt].
        grf: (..., 6) R Fx, Fy (N), Mz (N m), L Fx, Fy, Mz; heel and toe points only, Mz about the global origin.
        stick: (..., 20) x, y (m) of ``layout.STICK_NAMES``.
        muscle_forces: (..., 16) SEE force (N), may be slightly negative (1 N/m linear term).
        joint_moments: (..., 6) total moment on each joint DOF (N m): passive + muscles (+ M).
    """

    xdot: np.ndarray
    grf: np.ndarray
    stick: np.ndarray
    muscle_forces: np.ndarray
    joint_moments: np.ndarray



def _real(name: str, value: object) -> np.ndarray:
    """``value`` as a C-contiguous float64 array; anything but real numbers (complex, text, objects, booleans) is
    refused naming the argument, rather than cast."""
    if type(value) is np.ndarray and value.dtype == np.float64:
        return np.ascontiguousarray(value)
    a = np.asarray(value)
    if a.dtype.kind not in "fiu":
        raise ValueError(f"{name}: expected real numbers, got {a.dtype} values ({type(value).__name__})")
    return np.ascontiguousarray(a, dtype=np.float64)

class Gait2de:
    """Van den Bogert's gait2de: a sagittal 9-DOF, 7-segment, 16-muscle body (75 kg, 1.8 m).

    Args:
        params: model parameters (default: the original, ``Gait2deParams.default()``).
        fixed_trunk: ``(x, y, angle)`` (m, m, rad) to hold the trunk there: the trunk coordinates are taken from
            this tuple (whatever ``x`` holds), their speeds and accelerations are 0, gravity acts on the free
            legs and ``xdot`` has zeros in the trunk rows. ``None`` (default) = free body.
        ground_contact: False removes the ground: no contact forces at any of the ten points (the GRF output is 0).
            The seed paper's hip swing holds the trunk "so it will not fall, interact with ground"; True (default) is
            the original model.
        aid: the equilibrium aid (:class:`~nms_gym.body.aid.AidParams`): a pitch stabiliser, body-weight support and
            horizontal guidance on the trunk, added to the generalised forces inside the compiled model, so
            ``dynamics``, :func:`~nms_gym.body.simulate` and the closed loop all get it. It acts on a free trunk
            only. ``None`` (default) or a level of 0 is the body without aid, bit for bit.

    The state, input and output layout is documented in :mod:`nms_gym.body.layout`:
    ``x = [q(9), qdot(9), Lce/Lceopt(16), a(16)]``, ``u`` (16) excitations, ``M`` (9) optional loads.
    """

    nx = layout.NSTATES
    nu = layout.NMUS

    def __init__(self, params: Gait2deParams | None = None, *, fixed_trunk: tuple[float, float, float] | None = None,
                 ground_contact: bool = True, aid: AidParams | None = None):  # fmt: skip
        self.params = Gait2deParams.default() if params is None else params
        if not isinstance(self.params, Gait2deParams):
            raise TypeError(f"params: expected Gait2deParams, got {type(self.params).__name__}")
        packed = self.params.pack()
        if fixed_trunk is not None:
            ft = np.asarray(fixed_trunk, dtype=np.float64)
            if ft.shape != (3,) or not np.all(np.isfinite(ft)):
                raise ValueError(
                    f"fixed_trunk: expected three finite numbers (x m, y m, angle rad), got {fixed_trunk!r}"
                )
            packed[S_FIXED] = 1.0
            packed[S_TRUNK : S_TRUNK + 3] = ft
            fixed_trunk = (float(ft[0]), float(ft[1]), float(ft[2]))
        if not isinstance(ground_contact, bool):
            raise TypeError(f"ground_contact: expected True or False, got {ground_contact!r}")
        packed[S_CONTACT] = 1.0 if ground_contact else 0.0
        if aid is not None:
            if not isinstance(aid, AidParams):
                raise TypeError(f"aid: expected AidParams or None, got {type(aid).__name__}")
            packed[S_AID : S_AID + NAID] = pack_aid(aid, self.params)
        self.aid = aid
        self.fixed_trunk = fixed_trunk
        self.ground_contact = ground_contact
        self.packed = packed
        self.packed.setflags(write=False)
        self.handle = K.Gait2deHandle(self.packed)  # what compiled code built over the body interface takes
        self._zeros_m = np.zeros((1, layout.NDOF))

    def __repr__(self) -> str:
        ft = "" if self.fixed_trunk is None else f", fixed_trunk={self.fixed_trunk}"
        gc = "" if self.ground_contact else ", ground_contact=False"
        ad = "" if self.aid is None else f", aid=<level {self.aid.aid:g}>"
        return f"Gait2de(params=<{'default' if self.params == Gait2deParams.default() else 'custom'}>{ft}{gc}{ad})"

    # ------------------------------------------------------------------------------------------------------------
    def dynamics(self, x: np.ndarray, u: np.ndarray, M: np.ndarray | None = None) -> DynamicsOutput:
        """Evaluate the model: x (..., 50), u (..., 16), M (..., 9) or None. Leading shapes must match.

        The input domain: finite values, excitations in [U_MIN, U_MAX] = [0, 2] (the range over which the model is
        verified against the original; its reference walking solution uses excitations up to 2) and positive CE
        lengths (``nms_gym.body.kernels``). Inputs outside it are rejected, not clipped.

        Raises:
            ValueError: wrong shapes (naming the argument and the expected shape), inputs outside the domain (naming
                the argument and the entries), or finite inputs for which the model's outputs are not finite.
        """
        x = _real("x", x)
        u = _real("u", u)
        if x.shape == _ONE_X and u.shape == _ONE_U and M is None:  # fast path: one state, no loads
            out = np.empty(K.NOUT)
            code = K.dyn_one(x, u, self._zeros_m[0], False, self.packed, out, out, False)
            if code != K.OK:
                _raise_input(code, x, u, None)
            return _split(out)
        if x.ndim == 1 and u.ndim == 1 and (M is None or np.ndim(M) == 1):
            _check_shape("x", x, (layout.NSTATES,))
            _check_shape("u", u, (layout.NMUS,))
            has_m = M is not None
            m = _real("M", M) if has_m else self._zeros_m[0]
            if has_m:
                _check_shape("M", m, (layout.NDOF,))
            out = np.empty(K.NOUT)
            code = K.dyn_one(x, u, m, has_m, self.packed, out, out[: K.NJD], False)
            if code != K.OK:
                _raise_input(code, x, u, m if has_m else None)
            return _split(out)
        lead = x.shape[:-1]
        _check_shape("x", x, (*lead, layout.NSTATES))
        _check_shape("u", u, (*lead, layout.NMUS))
        has_m = M is not None
        n = int(np.prod(lead))
        X = np.ascontiguousarray(x).reshape(n, layout.NSTATES)
        U = np.ascontiguousarray(u).reshape(n, layout.NMUS)
        if has_m:
            m = _real("M", M)
            _check_shape("M", m, (*lead, layout.NDOF))
            MM = np.ascontiguousarray(m).reshape(n, layout.NDOF)
        else:
            MM = self._zeros_m
        out = np.empty((n, K.NOUT))
        bad, code = K.dyn_batch(X, U, MM, has_m, self.packed, out)
        if bad >= 0:
            _raise_input(code, X[bad], U[bad], MM[bad] if has_m else None, index=np.unravel_index(bad, lead))
        return _split(out.reshape(*lead, K.NOUT))

    def lce_jacobian_diagonal(self, x: np.ndarray, u: np.ndarray, M: np.ndarray | None = None) -> np.ndarray:
        """d(dLce_i/dt)/dLce_i (1/s) for each muscle at one state: the scalar Jacobians the integrator uses."""
        x = _real("x", x)
        u = _real("u", u)
        _check_shape("x", x, (layout.NSTATES,))
        _check_shape("u", u, (layout.NMUS,))
        has_m = M is not None
        m = _real("M", M) if has_m else self._zeros_m[0]
        out = np.empty(K.NOUT)
        jd = np.empty(K.NJD)
        code = K.dyn_one(x, u, m, has_m, self.packed, out, jd, True)
        if code != K.OK:
            _raise_input(code, x, u, m if has_m else None)
        return jd[: layout.NMUS]

    # ------------------------------------------------------------------------------------------------------------
    def equilibrium_lce(self, q: np.ndarray, a: np.ndarray | float = 0.0) -> np.ndarray:
        """Normalised CE lengths (..., 16) at which every muscle is isometric (dLce/dt = 0) at posture q (..., 9)
        and activation a (scalar, (16,) or (..., 16)).

        Solves F_SEE(Lce) = a F_iso(Lce) + F_PEE(Lce) per muscle by bisection on [0.1, 3] Lceopt (70 halvings,
        batched over the leading axes).
        """
        q = _real("q", q)
        if q.shape[-1:] != (layout.NDOF,):
            raise ValueError(f"q: expected shape (..., {layout.NDOF}), got {q.shape}")
        lead = q.shape[:-1]
        a = np.broadcast_to(_real("a", a), (*lead, layout.NMUS))
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(a))):
            raise ValueError("equilibrium_lce: q and a must be finite")
        x = np.zeros((math.prod(lead), layout.NSTATES))
        x[:, layout.Q] = q.reshape(-1, layout.NDOF)
        x[:, layout.ACT] = a.reshape(-1, layout.NMUS)
        u = np.array(a.reshape(-1, layout.NMUS), order="C")  # (a writable copy: one compiled signature)
        lce = np.empty((x.shape[0], layout.NMUS))
        # dLce/dt decreases through zero as Lce grows (tendon slackens, PEE stretches)
        K.equilibrium_lce_batch(x, u, self.packed, 0.1, 3.0, 70, lce)
        return lce.reshape(*lead, layout.NMUS)

    def initial_state(
        self, q: np.ndarray | None = None, qdot: np.ndarray | None = None, a: np.ndarray | float = 0.0
    ) -> np.ndarray:
        """A 50-state with the muscles isometric (dLce/dt = 0) at posture ``q`` and activation ``a``.

        Default ``q``: legs hanging with hip 0, knee -0.1 rad (just inside its -5 deg limit), ankle 0; the trunk at
        the held coordinates for a held trunk, else upright with the hip at 0.9538 m. ``qdot`` defaults to zeros
        (trunk speeds are always zero for a held trunk).
        """
        if q is None:
            q = np.array([0.0, 0.9538, 0.0, 0.0, -0.1, 0.0, 0.0, -0.1, 0.0])
        q = np.asarray(q, dtype=np.float64).copy()
        _check_shape("q", q, (layout.NDOF,))
        if self.fixed_trunk is not None:
            q[:3] = self.fixed_trunk
        x = np.zeros(layout.NSTATES)
        x[layout.Q] = q
        if qdot is not None:
            qd = np.asarray(qdot, dtype=np.float64)
            _check_shape("qdot", qd, (layout.NDOF,))
            x[layout.QDOT] = qd
            if self.fixed_trunk is not None:
                x[layout.TRUNK_QDOT] = 0.0
        x[layout.ACT] = np.broadcast_to(a, (layout.NMUS,))
        x[layout.LCE] = self.equilibrium_lce(q, a)
        return x


    def apply_impulse(self, x: np.ndarray, impulse: float) -> None:
        """A horizontal push: add ``impulse`` (N s, + forward) to the body's forward momentum at states ``x``
        (..., 50), in place, as an instantaneous change of the hip's forward speed by ``impulse / body_mass``. Every
        segment's centre of mass moves with the hip coordinate (q0), so the body's momentum changes by exactly the
        impulse and nothing else jumps. A force F held for d seconds is the impulse F·d compressed to one instant.

        Raises:
            ValueError: on a held trunk (its coordinates are not free) or a non-finite impulse.
        """
        if self.fixed_trunk is not None:
            raise ValueError("push: the trunk is held (a push needs a free body)")
        if not math.isfinite(impulse):
            raise ValueError(f"push: expected a finite impulse in N s, got {impulse!r}")
        x[..., layout.QDOT.start] += impulse / self.params.body_mass


def _split(out: np.ndarray) -> DynamicsOutput:
    return DynamicsOutput(
        out[..., K.O_XDOT : K.O_GRF],
        out[..., K.O_GRF : K.O_STICK],
        out[..., K.O_STICK : K.O_FORCE],
        out[..., K.O_FORCE : K.O_MOM],
        out[..., K.O_MOM : K.NOUT],
    )


def _check_shape(name: str, arr: np.ndarray, shape: tuple[int, ...]) -> None:
    if arr.shape != shape:
        lead = shape[:-1]
        want = f"({', '.join(map(str, lead))}{', ' if lead else ''}{shape[-1]})" if lead else f"({shape[-1]},)"
        raise ValueError(f"{name}: expected shape {want}, got {arr.shape}")


def _raise_input(code: int, x: np.ndarray, u: np.ndarray, m: np.ndarray | None, index: tuple | None = None) -> None:
    """The ValueError of a failed evaluation (``code`` from the kernels), naming the argument and its entries."""
    where = "" if index is None else f" at batch index {tuple(int(i) for i in index)}"
    for name, arr, names in (("x", x, layout.STATE_NAMES), ("u", u, layout.MUSCLE_NAMES), ("M", m, layout.LOAD_NAMES)):
        if arr is not None and not np.all(np.isfinite(arr)):
            bad = [names[i] for i in np.flatnonzero(~np.isfinite(arr))]
            raise ValueError(f"{name}: non-finite values{where} in entries {bad}")
    outside = (u < K.U_MIN) | (u > K.U_MAX)
    if np.any(outside):
        bad = {layout.MUSCLE_NAMES[i]: float(u[i]) for i in np.flatnonzero(outside)}
        raise ValueError(f"u: excitations must lie in [{K.U_MIN:g}, {K.U_MAX:g}]{where}, got {bad}")
    lce = x[layout.LCE]
    if np.any(lce <= 0.0):
        bad = {layout.STATE_NAMES[layout.LCE.start + i]: float(lce[i]) for i in np.flatnonzero(lce <= 0.0)}
        raise ValueError(f"x: CE lengths (Lce/Lceopt) must be positive{where}, got {bad}")
    if code == K.NONFINITE_OUTPUT:
        fastest = [layout.STATE_NAMES[i] for i in np.argsort(np.abs(x))[::-1][:3]]
        raise ValueError(
            f"x: the model's outputs are not finite{where} although its inputs are: the state is too extreme for it "
            f"(largest entries: {fastest})"
        )
    raise ValueError(f"invalid input{where} (code {code})")  # pragma: no cover
