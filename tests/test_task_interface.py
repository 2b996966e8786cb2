"""A second task built only from the task interface (``nms_gym.tasks.base``): hold the hip at a target angle.

It is defined here, in the test, to show that a new task needs no change to the engine or to ``nms_gym/envs``: a
parameter dataclass, a kernel state, two compiled kernels, a :class:`~nms_gym.tasks.Task` subclass and a
``register_task`` call; the generic adapters then make it a Gymnasium env (single and native vector).
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import gymnasium as gym
import numba as nb
import numpy as np
import pytest
from numba.experimental import structref

from nms_gym._config import TomlParams
from nms_gym._structs import KernelStruct, StructType, declare_struct
from nms_gym.body import layout
from nms_gym.envs import NmsEnv, NmsVectorEnv
from nms_gym.loop import CPGCoupling, LoopConfig
from nms_gym.tasks import (
    FIRST_TASK_CODE,
    TASKS,
    ObsEntry,
    Task,
    TaskKernels,
    observation_bounds,
    register_task,
    register_task_kernels,
)


@dataclass(frozen=True)
class HoldParams(TomlParams):
    target_rad: float = 0.3  # hip angle to hold (rad)
    tolerance_rad: float = 0.35  # |hip - target| beyond this ends the episode ("hip_out_of_range")
    w_error: float = 1.0
    two_legs: bool = False  # a second CPG on the left hip (to exercise the command modes)
    command_mode: str = "shared"

    @classmethod
    def default(cls) -> HoldParams:  # no packaged file: the dataclass defaults
        return cls()


@structref.register
class HoldStateType(StructType):
    pass


@declare_struct(HoldStateType)
class HoldState(KernelStruct):
    _fields = ("target", "tolerance", "w", "hip_row", "speed_row")


OBS = (
    ObsEntry("hip_angle", "rad", np.pi, -1.0, 1.0, "hip angle / pi"),
    ObsEntry("hip_speed", "rad/s", 10.0, -5.0, 5.0, "hip angular velocity / 10 rad/s"),
    ObsEntry("target", "rad", np.pi, -1.0, 1.0, "target hip angle / pi"),
)
_SCALE, _LOW32, _HIGH32 = observation_bounds(OBS)
_LOW, _HIGH = _LOW32.astype(np.float64), _HIGH32.astype(np.float64)


@nb.njit(cache=True)
def _hold_step(ks, st, action, prev_action, steps, terms, code):
    y = st.y
    for i in range(y.shape[0]):
        err = abs(y[i, ks.hip_row] - ks.target[i])
        terms[i, 0] = -ks.w * err
        terms[i, 1] = terms[i, 0]
        if code[i] == 0 and err > ks.tolerance:
            code[i] = FIRST_TASK_CODE  # Task.terminations[0]


@nb.njit(cache=True)
def _hold_observe(ks, st, prev_action, out):
    y = st.y
    for i in range(y.shape[0]):
        vals = (y[i, ks.hip_row], y[i, ks.speed_row], ks.target[i])
        for k in range(3):
            out[i, k] = np.float32(min(max(vals[k] / _SCALE[k], _LOW[k]), _HIGH[k]))


register_task_kernels(HoldState, TaskKernels(step=_hold_step, observe=_hold_observe))


class HoldHipTask(Task):
    name = "test_hold_hip"
    Params = HoldParams
    observations = OBS
    reward_terms = ("reward_error",)
    terminations = ("hip_out_of_range",)

    @classmethod
    def loop_config(cls, params: HoldParams) -> LoopConfig:
        cfg = LoopConfig.packaged("hip_swing")
        if params.two_legs:
            right = cfg.cpgs[0]
            left = CPGCoupling("L_hip", "L_hip", ("L_Iliopsoas",), ("L_Glutei",), right.params, right.flexor,
                               right.extensor)  # fmt: skip
            cfg = dataclasses.replace(cfg, cpgs=(right, left))
        return cfg

    def __init__(self, params, loop, n, control_dt, episode_steps=None):
        super().__init__(params, loop, n, control_dt, episode_steps)
        hip = layout.dof_index("R_hip")
        self.kernel_state = HoldState(np.full(n, params.target_rad), params.tolerance_rad, params.w_error, hip,
                                      layout.QDOT.start + hip)  # fmt: skip

    def reset_rows(self, rows, rngs, state):
        for i, rng in zip(rows, rngs, strict=True):
            self.kernel_state.target[i] = self.params.target_rad + rng.uniform(-0.05, 0.05)

    def observe(self, state, prev_action, out):
        _hold_observe(self.kernel_state, state, prev_action, out)

    def info_row(self, state, row):
        ks = self.kernel_state
        return {"hip_angle": state.y.item(row, ks.hip_row), "target_rad": ks.target.item(row)}

    def info(self, state):
        ks = self.kernel_state
        return {"hip_angle": state.y[:, ks.hip_row].copy(), "target_rad": ks.target.copy()}


register_task(HoldHipTask)


def _swing_action(env) -> np.ndarray:
    """The neutral command of every group: the CPG swings about ±0.5 rad, so the hold fails within seconds."""
    return env.unwrapped.engine.task.command.neutral_action.astype(np.float32)


def test_the_new_task_is_a_gymnasium_env_that_passes_the_checker():
    from gymnasium.utils.env_checker import check_env

    assert TASKS["test_hold_hip"] is HoldHipTask
    env = NmsEnv(task_name="test_hold_hip")
    assert env.observation_space.shape == (3,) and env.action_space.shape == (4,)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warnings.simplefilter("ignore", ResourceWarning)  # (files left open by other tests, collected here)
        check_env(env, skip_render_check=True)
    assert [str(w.message) for w in caught] == []


def test_reward_termination_and_info_come_from_the_task():
    env = gym.wrappers.TimeLimit(NmsEnv(task_name="test_hold_hip", episode_steps=500), max_episode_steps=500)
    obs, info = env.reset(seed=3)
    target = info["target_rad"]
    assert abs(target - 0.3) <= 0.05 and obs[2] == np.float32(target / np.pi)
    a = _swing_action(env)
    steps = 0
    for _ in range(500):
        obs, r, term, trunc, info = env.step(a)
        steps += 1
        assert r == pytest.approx(-abs(info["hip_angle"] - target), abs=0, rel=1e-15)
        if term:
            break
    assert term and not trunc and steps < 500  # the swing leaves the ±0.35 rad band
    assert info["termination"] == "hip_out_of_range"
    assert abs(info["hip_angle"] - target) > 0.35


def test_vector_env_of_the_new_task_equals_single_envs_and_autoresets():
    n = 3
    venv = NmsVectorEnv(num_envs=n, task_name="test_hold_hip", max_episode_steps=400, autoreset_mode="SameStep")
    singles = [NmsEnv(task_name="test_hold_hip", episode_steps=400) for _ in range(n)]
    ov, _ = venv.reset(seed=10)
    for i, e in enumerate(singles):
        o, _ = e.reset(seed=10 + i)
        np.testing.assert_array_equal(ov[i], o)
    a = _swing_action(singles[0])
    ended = 0
    for _ in range(300):
        ov, rv, tv, _, iv = venv.step(np.tile(a, (n, 1)))
        for i, e in enumerate(singles):
            o, r, te, _, info = e.step(a)
            assert r == rv[i] and te == tv[i]
            if te:
                assert iv["final_info"]["termination"][i] == "hip_out_of_range" == info["termination"]
                np.testing.assert_array_equal(iv["final_obs"][i], o)
                o, _ = e.reset()
                ended += 1
            np.testing.assert_array_equal(ov[i], o)
    assert ended >= n


@pytest.mark.parametrize(("mode", "dim", "groups"), [("shared", 4, [0, 0]), ("per_leg", 8, [0, 1]),
                                                      ("per_joint", 8, [0, 1])])  # fmt: skip
def test_command_modes_map_the_action_onto_the_cpgs(mode, dim, groups):
    env = NmsEnv(task_name="test_hold_hip", task={"two_legs": True, "command_mode": mode})
    eng = env.unwrapped.engine
    assert env.action_space.shape == (dim,) and eng.loop.n_cpg == 2
    assert eng.task.command.group_of_cpg.tolist() == groups
    env.reset(seed=0)
    a = np.linspace(-0.9, 0.9, dim).astype(np.float32)
    _, _, _, _, info = env.step(a)
    physical = eng.task.command.to_physical(a.astype(np.float64))
    np.testing.assert_array_equal(info["command"], physical)
    for c, g in enumerate(groups):  # each CPG got its group's block
        np.testing.assert_array_equal(eng.command[0, c], physical[4 * g : 4 * g + 4])


def test_the_engine_cache_keeps_to_the_package_types():
    """The engine steps a task defined outside the package through an uncached copy of its compiled step (see
    ``nms_gym._structs.kernel_for``): the package's cached dispatcher never sees the task's kernel state type."""
    from nms_gym import engine as E

    env = NmsEnv(task_name="test_hold_hip")
    env.reset(seed=0)
    env.step(_swing_action(env))
    assert env.unwrapped.engine._after_loop is not E._after_loop
    assert not any("Hold" in str(sig) for sig in E._after_loop.signatures)
