"""The closed loop: rhythm deletion, modifiers, the coupling table, loop files (the experiment: test_reproduce.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from nms_gym._config import ConfigError
from nms_gym.body.kernels import Gait2deHandle
from nms_gym.body.params import S_CE_W
from nms_gym.loop import ClosedLoop, LoopConfig, LoopModifiers
from nms_gym.neural import MLRCommand


def test_alpha_mlr_zero_deletes_the_movement_but_not_the_rhythm():
    loop = ClosedLoop()
    on = loop.simulate(6.0, MLRCommand(sigma_s=10.0))
    off = loop.simulate(6.0, MLRCommand(sigma_s=10.0, alpha_MLR_steps=((3.0, 0.0),)))
    np.testing.assert_array_equal(on.rg(0), off.rg(0))  # the RG keeps its phase
    late = off.t > 3.0
    assert np.all(off.layers[late, 0, 0] == 0.5) and np.all(off.layers[late, 0, 1] == 0.5)
    assert np.ptp(off.joint("R_hip")[off.t > 5.0]) < 0.25 * np.ptp(on.joint("R_hip")[on.t > 5.0])


def test_plateau_sigma_s_stops_the_rhythm():
    tr = ClosedLoop().simulate(8.0, MLRCommand(sigma_s=3.0))
    v = tr.rg(0)[tr.t > 4.0, 0]
    assert np.ptp(v) < 1e-3  # stuck on a plateau: no oscillation, so no swing either


def test_modifiers_neutral_equal_none_and_gain_scales_drive():
    loop = ClosedLoop()
    cmd = loop.command_buffer(2)
    st = loop.initial_state(2)
    mods = LoopModifiers.neutral(2)
    mods.mn_gain[1] = 0.5
    loop.advance(st, cmd, mods, 500)
    assert np.all(st.status == 0)
    assert st.u[1, 0] == pytest.approx(0.5 * st.layers[1, 0, 2], rel=1e-12) or st.u[1, 0] == 0.0
    # neutral row equals a separate single run, bit for bit
    one = loop.initial_state(1)
    loop.advance(one, loop.command_buffer(1), LoopModifiers.neutral(1), 500)
    np.testing.assert_array_equal(one.y[0], st.y[0])


def test_coupling_table_is_general():
    """Two CPGs (both hips) from data alone: the left one drives the left hip muscles."""
    base = LoopConfig.hip_swing()
    right = base.cpgs[0]
    left = dataclasses.replace(right, name="L_hip", joint="L_hip", flexors=("L_Iliopsoas",), extensors=("L_Glutei",))
    loop = ClosedLoop(dataclasses.replace(base, cpgs=(right, left)))
    tr = loop.simulate(4.0, (MLRCommand(sigma_s=10.0), MLRCommand(sigma_s=10.0)))
    assert tr.layers.shape[1] == 2 and np.ptp(tr.joint("L_hip")) > 0.5
    np.testing.assert_allclose(tr.joint("L_hip"), tr.joint("R_hip"), atol=1e-12)
    with pytest.raises(ConfigError, match="L_Psoas"):
        dataclasses.replace(right, flexors=("L_Psoas",))


def test_loop_file_rejects_unknown_keys(tmp_path):
    from importlib import resources

    text = (resources.files("nms_gym.loop") / "hip_swing.toml").read_text()
    bad = tmp_path / "loop.toml"
    bad.write_text(text.replace("mn_theta = 0.33", "mn_theta = 0.33\nmn_thetaa = 1.0"))
    with pytest.raises(ConfigError, match="mn_thetaa"):
        LoopConfig.from_toml(bad)


def test_sensor_delay_beyond_the_delay_line_is_rejected():
    from nms_gym.loop.closed_loop import HIST_LEN

    loop = ClosedLoop()
    st, cmd, mods = loop.initial_state(1), loop.command_buffer(1), LoopModifiers.neutral(1)
    mods.sensor_delay[:] = HIST_LEN
    with pytest.raises(ValueError, match="sensor_delay"):
        loop.advance(st, cmd, mods, 1)
    mods.sensor_delay[:] = 30  # a valid delay: the delayed reflex changes the motion
    loop.advance(st, cmd, mods, 2000)
    ref = loop.initial_state(1)
    loop.advance(ref, cmd, LoopModifiers.neutral(1), 2000)
    assert np.all(st.status == 0) and not np.array_equal(st.y, ref.y)
    with pytest.raises(ValueError, match="t_end"):
        loop.simulate(float("nan"))


def test_write_commands_puts_the_four_values_in_their_columns_and_checks_the_shape():
    cl = ClosedLoop()
    buf = cl.command_buffer(3)
    cmd = np.arange(12.0).reshape(3, 1, 4) + 1.0
    cl.write_commands(buf, cmd)
    for e in range(3):
        m = MLRCommand.for_params(cl.side_params[0][0])
        packed = dataclasses.replace(m, i0=cmd[e, 0, 0], sigma_s=cmd[e, 0, 1], alpha_MLR=cmd[e, 0, 2],
                                     theta_MLR=cmd[e, 0, 3]).pack()  # fmt: skip
        np.testing.assert_array_equal(buf[e, 0, : len(packed)], packed)
    with pytest.raises(ValueError, match="command: expected shape"):
        cl.write_commands(buf, cmd[:, 0, :])


def _free_loop_at_walking_start(walking_result21, nodes, substep: float | None = None, ce_only_w: bool = False):
    """A ClosedLoop with a free trunk (ground contact on) whose body rows start at result21's ``nodes`` (the hip
    swing network then drives the hip muscles; the others are silent, so the body stumbles in contact).
    ``ce_only_w``: the loop's body handle carries ``S_CE_W``, i.e. the CE-only W from before ROS2-F."""
    base = LoopConfig.hip_swing()
    loop = ClosedLoop(dataclasses.replace(base, fixed_trunk=None, substep=substep or base.substep))
    if ce_only_w:
        packed = loop.body.packed.copy()
        packed[S_CE_W] = 1.0
        packed.setflags(write=False)
        loop.body.handle = Gait2deHandle(packed)  # (what the compiled loop is given: the body's packed parameters)
    _, data, _ = walking_result21
    st = loop.initial_state(len(nodes))
    st.y[:, : loop.nx] = data[nodes, : loop.nx]
    st.hist[:] = st.y[:, loop.network.jdof][:, :, None]
    return loop, st


def test_free_trunk_loop_batched_equals_single_runs_bit_for_bit(walking_result21):
    nodes = [0, 100, 200]
    loop, st = _free_loop_at_walking_start(walking_result21, nodes)
    loop.advance(st, loop.command_buffer(3), LoopModifiers.neutral(3), 300)
    assert np.all(st.status == 0)
    for e, node in enumerate(nodes):
        _, one = _free_loop_at_walking_start(walking_result21, [node])
        loop.advance(one, loop.command_buffer(1), LoopModifiers.neutral(1), 300)
        np.testing.assert_array_equal(one.y[0], st.y[e])


def test_free_trunk_loop_in_contact_is_accurate_at_the_default_substep(walking_result21):
    """The loop's ROS2 stage is the body's: with a free trunk in ground contact it carries the ground friction in W.
    Over 0.3 s from result21's first node, the 1 ms loop stays within 0.01 rad of a 50x finer one in every joint
    angle (measured 0.0019 rad; 0.0012 with the friction slope instead of its secant); with the CE-only W from
    before ROS2-F the same loop is 0.026 rad off."""
    coarse, st = _free_loop_at_walking_start(walking_result21, [0])
    ce, st_ce = _free_loop_at_walking_start(walking_result21, [0], ce_only_w=True)
    fine, st_f = _free_loop_at_walking_start(walking_result21, [0], substep=coarse.h / 50)
    err = err_ce = 0.0
    for _ in range(30):  # samples every 10 ms
        coarse.advance(st, coarse.command_buffer(1), LoopModifiers.neutral(1), 10)
        ce.advance(st_ce, ce.command_buffer(1), LoopModifiers.neutral(1), 10)
        fine.advance(st_f, fine.command_buffer(1), LoopModifiers.neutral(1), 500)
        err = max(err, float(np.abs(st.y[0, 3:9] - st_f.y[0, 3:9]).max()))
        err_ce = max(err_ce, float(np.abs(st_ce.y[0, 3:9] - st_f.y[0, 3:9]).max()))
    assert st.status[0] == 0 and st_ce.status[0] == 0 and st_f.status[0] == 0 and st.t[0] == pytest.approx(0.3)
    assert err <= 0.01, err
    assert err_ce > 0.02, err_ce  # the check can fail: the loop's W is not the CE-only one
    assert st.y[0, 0] - walking_result21[1][0, 0] > 0.2  # it moved on (0.35 m)
