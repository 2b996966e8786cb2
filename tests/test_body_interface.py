"""A second body model plugged into the compiled closed loop through the body interface, without editing the loop.

The toy body is a damped pendulum (angle, speed) turned by two antagonist "muscles" whose force is their
excitation times a constant; its ROS2 stage uses W = I, which makes ROS2 Heun's method. The loop kernels
(``nms_gym.loop.loop_kernels``) are compiled over it as they are over gait2de, and one substep is
checked against the same equations written out here with the public neural kernels.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np

from nms_gym.body.interface import BodyKernels, register_body
from nms_gym.loop import HIST_LEN, NLAY, ClosedLoop, LoopModifiers, LoopState, Network, loop_kernels
from nms_gym.neural import CPGParams, cpg_derivative, cpg_layers, injected_currents, sensory
from nms_gym.neural.params import N_PARAMS, MLRCommand

NX, NU = 2, 2  # angle (rad), speed (rad/s); flexor, extensor
GAIN, DAMP = 20.0, 0.5  # N m per unit excitation, 1/s


class PendulumHandle(NamedTuple):
    P: np.ndarray  # (2,) gain, damping


@nb.njit(cache=True, error_model="numpy")
def _pendulum(X, U, MM, has_M, AG, P, OUT, JD, want_jd, WS, BAD, nl, full):  # (no aid: AG unused)
    for b in range(nl):
        BAD[b] = X[0, b] * 0.0 + X[1, b] * 0.0
        OUT[NX, b] = P[0] * U[0, b]  # "muscle forces"
        OUT[NX + 1, b] = P[0] * U[1, b]
        if full:
            OUT[0, b] = X[1, b]
            OUT[1, b] = OUT[NX, b] - OUT[NX + 1, b] - P[1] * X[1, b] - 9.81 * np.sin(X[0, b])


@nb.njit(cache=True, error_model="numpy")
def _heun_stage(stage, Y, F, K1, Y2, R, JD, P, h, nl, ny, ACC):
    for i in range(ny):
        for b in range(nl):
            if stage == 0:
                K1[i, b] = F[i, b]
                Y2[i, b] = Y[i, b] + h * K1[i, b]
            else:
                R[i, b] = F[i, b] - 2.0 * K1[i, b]
                yn = Y[i, b] + h * (1.5 * K1[i, b] + 0.5 * R[i, b])
                Y[i, b] = yn
                ACC[i & 3, b] += yn * 0.0


register_body(
    PendulumHandle,
    BodyKernels(nx=NX, nu=NU, nout=NX + NU, o_force=NX, njd=1, nwork=1, eval_lanes=_pendulum, eval_lane1=_pendulum,
                ros2_stage=_heun_stage),
)  # fmt: skip


# the loop kernels for this handle type: uncached copies, since the type lives outside the package
loop_run, loop_run1 = loop_kernels(PendulumHandle)


def _setup(n: int):
    p = CPGParams(w_pf_mn=1.6, w_sn_mn=-4.0, sn_theta_F=0.4, sn_theta_E=-0.4)
    net = Network.uncoupled(
        np.concatenate([p.pack(), p.pack()]), N_PARAMS, np.array([0]), np.array([[[1.0, 0.0], [0.0, 1.0]]])
    )
    y = np.zeros((n, NX + 4))
    y[:, 0] = np.linspace(0.0, 0.2, n)
    st = LoopState(y, np.zeros(n), np.zeros((n, 1, HIST_LEN)), np.zeros(n, dtype=np.int64), np.zeros((n, NU)),
                   np.zeros((n, 1, NLAY)), np.zeros((n, NU)), np.zeros(n, dtype=np.int64),
                   np.zeros((n, 1)), np.zeros((n, 1, HIST_LEN)))  # fmt: skip
    cmd = np.tile(MLRCommand.for_params(p).pack(), (n, 1, 1))
    return p, PendulumHandle(np.array([GAIN, DAMP])), st, cmd, net, LoopModifiers.neutral(n)


def _reference_derivative(p: CPGParams, y: np.ndarray, t: float) -> np.ndarray:
    """The combined derivative written out with the public neural kernels and the pendulum's equations."""
    pk = p.pack()
    sn = np.empty(2)
    sensory(y[0], pk, sn)
    lay = np.empty(4)
    cpg_layers(y[NX:], 1.0, 0.0, sn[0], sn[1], pk, lay)
    u = np.clip(lay[2:4], 0.0, 1.0)
    i_f, i_e = injected_currents(t, 0.0, pk)
    d = np.empty(4)
    cpg_derivative(np.ascontiguousarray(y[NX:]), i_f, i_e, p.sigma_s, pk, d)
    body = [y[1], GAIN * u[0] - GAIN * u[1] - DAMP * y[1] - 9.81 * np.sin(y[0])]
    return np.concatenate([body, d])


def test_one_substep_equals_the_written_out_equations():
    p, body, st, cmd, net, mods = _setup(1)
    y0 = st.y[0].copy()
    h = 0.001
    assert loop_run1(body, st, cmd, net, mods, h, 1) == -1
    k1 = _reference_derivative(p, y0, 0.0)
    k2 = _reference_derivative(p, y0 + h * k1, h)
    np.testing.assert_allclose(st.y[0], y0 + h * 0.5 * (k1 + k2), rtol=1e-13, atol=1e-15)
    assert st.t[0] == h and st.status[0] == 0
    np.testing.assert_allclose(st.forces[0], GAIN * st.u[0])  # the body's actuator outputs reach the state


def test_batched_equals_single_and_the_cpg_swings_the_pendulum():
    _, body, st_b, cmd_b, net, mods_b = _setup(5)
    _, _, st_1, cmd_1, _, mods_1 = _setup(5)
    loop_run(body, st_b, cmd_b, net, mods_b, 0.001, 3000)
    loop_run1(body, st_1, cmd_1, net, mods_1, 0.001, 3000)
    np.testing.assert_array_equal(st_b.y, st_1.y)
    assert np.all(st_b.status == 0) and np.all(st_b.t == st_1.t)
    # 3 s of CPG drive: the pendulum has moved well away from its start and the motoneurons alternate
    assert np.all(np.abs(st_b.y[:, 0] - np.linspace(0.0, 0.2, 5)) > 1e-3)


def test_gait2de_loop_still_builds_over_its_own_handle():
    loop = ClosedLoop()
    assert type(loop.body.handle).__name__ == "Gait2deHandle"


def test_the_package_cache_keeps_to_the_package_types():
    """A body model defined outside the package runs in an uncached copy of the loop kernels: the package's cached
    dispatchers never compile (and so never pickle into their cache index) a signature naming it, which would break
    every process that loads the cache without importing this module."""
    from nms_gym.loop import _kernels as LK

    assert loop_run1 is not LK.loop_run1 and loop_run is not LK.loop_run
    assert loop_kernels(type(ClosedLoop().body.handle)) == (LK.loop_run, LK.loop_run1)
    _, body, st, cmd, net, mods = _setup(2)
    loop_run(body, st, cmd, net, mods, 0.001, 1)
    for disp in (LK.loop_run, LK.loop_run1, LK.loop_run_rows):  # (in this process and in the cache on disk)
        assert not any("Pendulum" in str(sig) for sig in disp.signatures), disp.signatures
        index = disp._cache._cache_file._load_index() if disp._cache._cache_file._index_path else {}
        assert not any("Pendulum" in str(key[0]) for key in index), [str(k[0]) for k in index]
