"""A second task built only from the task interface (``nms_gym.tasks.base``): hold the hip at a target angle.

It is defined here, in the test, to show that a new task needs no change to the engine or to ``nms_gym/envs``, and
that it is a page of code (a test counts its lines): a parameter dataclass, an observation table, a kernel state, two
compiled kernels of one row with named columns, a :class:`~nms_gym.tasks.Task` subclass and a ``register_task`` call;
the generic adapters then make it a Gymnasium env (single and native vector), and its tables make the ``info``.
"""

from __future__ import annotations

import dataclasses
import inspect
import warnings
from dataclasses import dataclass

import gymnasium as gym
import numba as nb
import numpy as np
import pytest

from nms_gym._config import TomlParams
from nms_gym._structs import struct_class
from nms_gym.body import layout
from nms_gym.envs import NmsEnv, NmsVectorEnv
from nms_gym.loop import CPGCoupling, LoopConfig
from nms_gym.tasks import FIRST_TASK_CODE, TASKS, ObsEntry, Task, TaskKernels, field_index, register_task


# --- the task ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class HoldParams(TomlParams):  # (no packaged file: its defaults are the dataclass's)
    network: str = "hip_swing"  # the network it runs on (Task.loop_config's default reads it)
    target_rad: float = 0.3  # hip angle to hold (rad)
    tolerance_rad: float = 0.35  # |hip - target| beyond this ends the episode ("hip_out_of_range")
    w_error: float = 1.0
    command_mode: str = "shared"


OBSERVATIONS = (
    ObsEntry("hip_angle", "rad", np.pi, -1.0, 1.0, "hip angle / pi", info="hip_angle"),
    ObsEntry("hip_speed", "rad/s", 10.0, -5.0, 5.0, "hip angular velocity / 10 rad/s"),
    ObsEntry("target", "rad", np.pi, -1.0, 1.0, "target hip angle / pi", info="target_rad"),
)
OBS, TERM = field_index(OBSERVATIONS), field_index(("reward_error",))
HoldState = struct_class("HoldState", ("target", "tolerance", "w", "hip"), __name__)


@nb.njit(cache=True)
def _hold_step(ks, st, i, action, prev_action, steps, terms):
    err = abs(st.y[i, ks.hip] - ks.target[i])
    terms[i, TERM.reward_error] = -ks.w * err
    return FIRST_TASK_CODE if err > ks.tolerance else 0  # Task.terminations[0]


@nb.njit(cache=True)
def _hold_observe(ks, st, i, prev_action, obs, info):
    obs[i, OBS.hip_angle] = st.y[i, ks.hip]
    obs[i, OBS.hip_speed] = st.y[i, layout.QDOT.start + ks.hip]
    obs[i, OBS.target] = ks.target[i]


@register_task
class HoldHipTask(Task):
    name = "test_hold_hip"
    Params = HoldParams
    observations = OBSERVATIONS
    reward_terms = ("reward_error",)
    terminations = ("hip_out_of_range",)
    kernels = TaskKernels(_hold_step, _hold_observe)
    kernel_state_class = HoldState

    def __init__(self, params, loop, n, control_dt, episode_steps=None):
        super().__init__(params, loop, n, control_dt, episode_steps)
        self.kernel_state = HoldState(np.zeros(n), params.tolerance_rad, params.w_error, layout.dof_index("R_hip"))

    def reset_rows(self, rows, rngs, state):
        for i, rng in zip(rows, rngs, strict=True):
            self.kernel_state.target[i] = self.params.target_rad + rng.uniform(-0.05, 0.05)


# --- end of the task --------------------------------------------------------------------------------------------
@register_task
class TwoLegHoldTask(HoldHipTask):
    """The same task with a second CPG on the left hip (to exercise the command modes)."""

    name = "test_hold_two_legs"

    @classmethod
    def loop_config(cls, params: HoldParams) -> LoopConfig:
        cfg = LoopConfig.named(params.network)
        right = cfg.cpgs[0]
        left = CPGCoupling("L_hip", "L_hip", ("L_Iliopsoas",), ("L_Glutei",), right.params, right.flexor,
                           right.extensor)  # fmt: skip
        return dataclasses.replace(cfg, cpgs=(right, left))


def test_the_task_is_a_page_of_code():
    """The task between the markers (parameters, tables, kernel state, kernels, class, registration) is at most 40
    lines of code, blank and comment lines not counted."""
    src = inspect.getsource(inspect.getmodule(HoldHipTask))
    body = src.split("# --- the task ")[1].split("# --- end of the task")[0]
    code = [ln for ln in body.splitlines()[1:] if ln.strip() and not ln.strip().startswith("#")]
    assert len(code) <= 40, len(code)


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
    env = NmsEnv(task_name="test_hold_two_legs", task={"command_mode": mode})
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
    assert env.unwrapped.engine._observe_rows is not E._observe_rows
    for kernel in (E._after_loop, E._observe_rows):
        assert not any("Hold" in str(sig) for sig in kernel.signatures)
