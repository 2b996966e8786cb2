"""nms_gym/Walk-v0 and the walking task: the aid per episode and per row, pushes as an engine perturbation, the
physical terminations, the command modes, the reward's terms, the episode's clinical metrics and bad input."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import nms_gym  # noqa: F401
from nms_gym.body import layout
from nms_gym.engine import Engine, EngineConfig, RandomPushes
from nms_gym.envs import WalkEnv, WalkVectorEnv
from nms_gym.tasks.walk import EPISODE_METRIC_NAMES, REWARD_TERMS


def _neutral(env) -> np.ndarray:
    return env.unwrapped.engine.task.command.neutral_action.astype(np.float32)


def _engine(n: int, **kw) -> Engine:
    e = Engine(n, EngineConfig("walk", 0.02, **kw))
    e.reset_rows(np.arange(n), [np.random.default_rng(i) for i in range(n)])
    return e


def test_a_split_control_step_is_bit_for_bit_the_whole_one():
    """A push on one row splits every row's control step at its substep: the others must not notice."""
    whole, split = _engine(1), _engine(2)
    a1 = whole.task.command.neutral_action[None, :]
    split.schedule_push(1, 0.113, 5.0)  # inside step 6 (0.10 .. 0.12 s), substep 13
    for _ in range(20):
        whole.advance(a1)
        split.advance(np.repeat(a1, 2, axis=0))
    np.testing.assert_array_equal(split.state.y[0], whole.state.y[0])
    np.testing.assert_array_equal(split.observation()[0], whole.observation()[0])
    assert not np.array_equal(split.state.y[1], whole.state.y[0])


def test_a_push_changes_the_forward_momentum_by_its_impulse_at_its_substep():
    base, pushed = _engine(1), _engine(1)
    a = base.task.command.neutral_action[None, :]
    pushed.schedule_push(0, 0.2, 7.5)  # at the start of step 11: nothing else changes within the substep
    for _ in range(10):
        base.advance(a)
        pushed.advance(a)
    np.testing.assert_array_equal(pushed.state.y, base.state.y)
    pushed.loop.body.apply_impulse(base.state.y[0, : layout.NSTATES], 7.5)  # the same jump by hand
    base.advance(a)
    pushed.advance(a)
    np.testing.assert_array_equal(pushed.state.y, base.state.y)


def test_random_pushes_are_seeded_and_a_held_trunk_refuses_them():
    def run(seed):
        env = gym.make("nms_gym/Walk-v0", push_force_n=300.0, push_interval_s=0.3)
        env.reset(seed=seed)
        return np.array([env.step(_neutral(env))[0] for _ in range(40)])

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    quiet = gym.make("nms_gym/Walk-v0")
    quiet.reset(seed=3)
    assert not np.array_equal(a, np.array([quiet.step(_neutral(quiet))[0] for _ in range(40)]))
    with pytest.raises(ValueError, match="push_force_n"):
        Engine(1, EngineConfig("hip_swing_v1", 0.02, pushes=RandomPushes(100.0, 1.0)))
    with pytest.raises(ValueError, match="push_interval_s"):
        gym.make("nms_gym/Walk-v0", push_force_n=100.0, push_interval_s=0.0)


def test_the_aid_level_is_set_per_episode_and_per_row():
    env = gym.make("nms_gym/Walk-v0")
    obs, info = env.reset(seed=0)
    names = [o.name for o in env.unwrapped.engine.observations]
    k = names.index("aid_level")
    assert obs[k] == 1.0 and info["aid_level"] == 1.0
    obs, info = env.reset(seed=0, options={"aid": 0.3})
    assert obs[k] == pytest.approx(0.3) and info["aid_level"] == 0.3
    obs, info = env.reset(seed=0)  # it stays until changed (a curriculum's level)
    assert info["aid_level"] == 0.3
    np.testing.assert_array_equal(env.unwrapped.engine.mods.aid_gain, [0.3])
    vec = gym.make_vec("nms_gym/Walk-v0", num_envs=3, vectorization_mode="vector_entry_point")
    _, info = vec.reset(seed=0, options={"aid": np.array([1.0, 0.5, 0.0])})
    np.testing.assert_array_equal(info["aid_level"], [1.0, 0.5, 0.0])
    _, info = vec.reset(options={"reset_mask": np.array([False, True, False]), "aid": 0.8})
    np.testing.assert_array_equal(vec.unwrapped.engine.mods.aid_gain, [1.0, 0.8, 0.0])
    for bad in (1.5, -0.1, float("nan"), True, "x", [0.1, 0.2]):
        with pytest.raises(ValueError, match="aid"):
            env.reset(options={"aid": bad})


def test_aid_gain_equals_the_network_at_that_level():
    """A row's aid gain a on the network's aid at level 1 is the network's aid at level a (to rounding)."""
    from nms_gym.studies.walking import WalkExperiment, simulate_walk

    run = simulate_walk(WalkExperiment(duration_s=1.0, aid=0.6))  # through the engine: level 1 x gain 0.6
    from nms_gym.loop import ClosedLoop, LoopModifiers

    exp = WalkExperiment(duration_s=1.0, aid=0.6)
    loop = ClosedLoop(exp.config())  # the packed level 0.6, gain 1
    st = loop.initial_state(1)
    cmd = loop.command_buffer(1)
    mods = LoopModifiers.neutral(1)
    loop.advance(st, cmd, mods, 1000)
    np.testing.assert_allclose(st.y[0, :9], run.x[-1, :9], rtol=0, atol=1e-7)


def test_without_aid_the_fall_is_named_by_its_physical_event():
    env = gym.make("nms_gym/Walk-v0", aid=0.0)
    env.reset(seed=0)
    steps = 0
    for _ in range(200):
        _, _, term, trunc, info = env.step(_neutral(env))
        steps += 1
        if term or trunc:
            break
    assert term and steps < 50
    assert info["termination"] == "trunk_toppled_backward"  # (it ended as "Hamstrings CE <= 0" before)
    assert info["trunk_pitch_rad"] > 0.5
    assert {f"clinical_{m}" for m in EPISODE_METRIC_NAMES} <= set(info)


def _check_state(eng: Engine) -> str:
    """The termination the task's compiled step gives the engine's current state (the step's check alone)."""
    eng._after_loop(eng.task.kernel_state, eng.state, eng._action, eng.prev_action, eng.steps, eng._terms, eng.code,
                    eng._obs_raw.copy(), eng._info_raw.copy(), *eng._obs_bounds,
                    np.empty(eng._obs_shape, dtype=np.float32))  # fmt: skip
    return eng.reasons[eng.code[0]]


def test_a_muscle_domain_exit_is_reported_as_the_consequence_of_a_physical_event():
    eng = _engine(1)
    eng.advance(eng.task.command.neutral_action[None, :])
    assert _check_state(eng) == ""
    eng.state.y[0, layout.LCE.start + 3] = -0.01  # a CE length <= 0 in a body that is upright
    assert _check_state(eng) == "muscle_domain_exit"
    msg = eng.end_info(0)["failure"]
    assert msg.startswith("CE length of R_Rectus <= 0") and "trunk pitch" in msg and "hip height 0.900 m" in msg
    eng.state.y[0, 2] = 0.6  # and the trunk toppled backward: that is what ended the episode
    assert _check_state(eng) == "trunk_toppled_backward"
    eng.state.y[0, 2] = -0.8
    assert _check_state(eng) == "trunk_toppled_forward"
    eng.state.y[0, 2] = 0.0
    eng.state.y[0, 1] = 0.65
    assert _check_state(eng) == "hip_below_min_height"
    eng.state.y[0, 1] = 0.72  # a knee on the ground: the hip low, the legs folded under it
    eng.state.y[0, [3, 4]] = [1.6, -2.6]
    assert _check_state(eng) == "non_foot_ground_contact"


def test_walking_at_the_neutral_command_truncates_with_the_gait_metrics():
    env = gym.make("nms_gym/Walk-v0", max_episode_steps=500, episode_steps=500)
    env.reset(seed=0)
    total, terms = 0.0, dict.fromkeys(REWARD_TERMS, 0.0)
    for _ in range(500):
        _, r, term, trunc, info = env.step(_neutral(env))
        assert r == sum(info[t] for t in REWARD_TERMS)  # the terms sum to the reward, in order
        total += r
        for t in REWARD_TERMS:
            terms[t] += info[t]
        if term or trunc:
            break
    assert trunc and not term
    assert 1.05 < info["clinical_speed_m_s"] < 1.35 and 1.0 < info["clinical_stride_time_s"] < 1.2
    assert info["clinical_n_strides"] >= 6 and 30 < info["clinical_hip_rom_deg"] < 60
    assert terms["reward_alive"] == 500.0 and abs(terms["reward_smooth"]) < 1e-12  # (float32 actions)
    assert -0.4 * 500 < terms["reward_speed"] < 0.0


@pytest.mark.parametrize(("mode", "n_act"), [("shared", 4), ("per_leg", 8), ("per_joint", 24)])
def test_command_modes(mode, n_act):
    env = gym.make("nms_gym/Walk-v0", command_mode=mode)
    assert env.action_space.shape == (n_act,) and env.observation_space.shape == (46 + n_act,)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(n_act, dtype=np.float32))
    assert info["command"].shape == (n_act,)
    np.testing.assert_allclose(info["command"][:4], [0.0, 15.5, 1.0, 0.0])


@pytest.mark.parametrize(("kwargs", "named"), [
    ({"command_mode": "per_arm"}, "command_mode"), ({"aid": 2.0}, "aid"), ({"aid": True}, "aid"),
    ({"target_speed": -1.0}, "target_speed"), ({"target_speed": [1.4, 1.0]}, "target_speed"),
    ({"speed_change_probability": 3}, "speed_change_probability"), ({"push_force_n": -5}, "push_force_n"),
    ({"push_interval_s": 2.0}, "push_interval_s"), ({"task": {"w_speed": -1.0}}, "w_speed"),
    ({"task": {"network": "hip_swing_v1"}}, "network"), ({"task": {"walk_speed": 1.0}}, "walk_speed"),
])  # fmt: skip
def test_bad_input_names_the_field(kwargs, named):
    with pytest.raises((ValueError, TypeError), match=named):
        gym.make("nms_gym/Walk-v0", **kwargs)


def test_an_unknown_kwarg_is_an_error():
    with pytest.raises(TypeError, match="walk_speed"):
        WalkEnv(walk_speed=1.0)
    with pytest.raises(TypeError, match="walk_speed"):
        WalkVectorEnv(2, walk_speed=1.0)


def test_the_target_speed_is_drawn_and_may_change():
    env = gym.make("nms_gym/Walk-v0", target_speed=[0.8, 1.5], speed_change_probability=1.0)
    targets = set()
    for s in range(4):
        _, info = env.reset(seed=s)
        targets.add(round(info["target_speed_m_s"], 6))
        assert 0.8 <= info["target_speed_m_s"] <= 1.5
    assert len(targets) == 4
    ks = env.unwrapped.engine.task.kernel_state
    assert 8.0 <= ks.change_time[0] <= 12.0 and ks.target_next[0] != ks.target[0]


def test_the_docstring_tables_are_the_tasks():
    doc = WalkEnv.__doc__
    for section in ("## Description", "## Action Space", "## Observation Space", "## Rewards", "## Starting State",
                    "## Episode End", "## Arguments", "## Version History"):  # fmt: skip
        assert section in doc
    env = gym.make("nms_gym/Walk-v0")
    for i, o in enumerate(env.unwrapped.engine.observations):
        assert f"| {i} | {o.name} — {o.description} | {o.unit} |" in doc


@pytest.mark.parametrize("task", ["walk", "hip_swing_v1"])
def test_a_batch_split_over_threads_is_bit_for_bit_one_thread(task):
    """The native batch runs its row ranges in parallel threads (one per core it may use): the same numbers."""
    from nms_gym.loop.closed_loop import PARALLEL_MIN_ROWS

    n = PARALLEL_MIN_ROWS + 37  # three blocks, the last one partial
    out = []
    for threads in (1, 2, 3):
        eng = Engine(n, EngineConfig(task, 0.02))
        eng.loop.threads = threads
        eng.reset_rows(np.arange(n), [np.random.default_rng(i) for i in range(n)])
        rng = np.random.default_rng(7)
        for _ in range(15):
            eng.advance(rng.uniform(-1, 1, (n, eng.action_dim)))
        out.append((eng.observation().copy(), eng.state.y.copy()))
    for obs, y in out[1:]:
        np.testing.assert_array_equal(obs, out[0][0])
        np.testing.assert_array_equal(y, out[0][1])


def test_the_aid_curriculum_lowers_the_aid_on_success_and_raises_it_on_failure():
    from types import SimpleNamespace

    from nms_gym.envs.sb3 import AidCurriculum, SB3VecEnv

    venv = gym.make_vec("nms_gym/Walk-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        autoreset_mode="SameStep")  # fmt: skip
    env = SB3VecEnv(venv)
    cb = AidCurriculum(start=0.6, step=0.2, floor=0.1, promote=0.75, demote=0.5, window=4)
    cb.model = SimpleNamespace(get_env=lambda: env, logger=SimpleNamespace(record=lambda *a: None))
    cb._on_training_start()
    env.reset()
    np.testing.assert_array_equal(venv.unwrapped.engine.task.aid_levels(), [0.6, 0.6])
    ok = {"TimeLimit.truncated": True}
    fall = {"TimeLimit.truncated": False, "termination": "trunk_toppled_backward"}
    for infos, level in (([ok, ok], 0.6), ([ok, fall], 0.4), ([ok, ok], 0.4), ([ok, ok], 0.2), ([ok, ok], 0.2),
                         ([ok, ok], 0.1), ([fall, fall], 0.1), ([fall, ok], 0.3)):  # fmt: skip
        cb.locals = {"dones": np.array([True, True]), "infos": infos}
        cb._on_step()
        assert cb.level == pytest.approx(level)
    env.reset()  # the new level applies from the sub-envs' next resets
    np.testing.assert_allclose(venv.unwrapped.engine.task.aid_levels(), [0.3, 0.3])
    assert [round(h[1], 6) for h in cb.history] == [0.6, 0.4, 0.2, 0.1, 0.3]
    with pytest.raises(ValueError, match="AidCurriculum"):
        AidCurriculum(start=0.5, floor=0.6)


def test_a_long_episode_is_not_allocated_up_front():
    env = gym.make("nms_gym/Walk-v0", max_episode_steps=10**12, episode_steps=10**7)  # (the longest accepted)
    env.reset(seed=0)
    assert env.unwrapped.engine.task.kernel_state.trace.nbytes < 2e6  # 10,001 steps x 20 columns, grown on demand


@pytest.mark.parametrize(("env_id", "hip_obs"), [("nms_gym/HipSwing-v1", 0), ("nms_gym/Walk-v0", 5),
                                                ("nms_gym/DBS-v1", 0)])
def test_a_failed_state_ends_with_a_finite_in_bounds_observation(env_id, hip_obs):
    """An injected non-finite state (never seen in fuzzing): numerical failure, the row's last valid observation,
    a finite reward, and the episode's metrics up to the failure."""
    env = gym.make(env_id)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, dtype=np.float32)
    for _ in range(5):
        last = env.step(a)[0]
    env.unwrapped.engine.state.y[0, 3] = np.nan
    obs, r, term, _, info = env.step(a)
    assert term and info["termination"] == "numerical_failure" and "non-finite" in info["failure"]
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs) and np.isfinite(r)
    assert obs[hip_obs] == last[hip_obs]  # the entry that reads the failed hip angle: its last valid value
    assert any(k.startswith("clinical_") for k in info)
    vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    vec.reset(seed=0)
    vec.step(np.zeros((2, *env.action_space.shape), dtype=np.float32))
    vec.unwrapped.engine.state.y[1, 3] = np.nan
    obs, r, term, _, _ = vec.step(np.zeros((2, *env.action_space.shape), dtype=np.float32))
    assert term.tolist() == [False, True] and np.all(np.isfinite(obs)) and np.all(np.isfinite(r))
