"""Gymnasium environments: API compliance, determinism, batching, robustness, rewards, PD effects."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import nms_gym
from nms_gym.envs import HipSwingV1Env, HipSwingV1VectorEnv, HipSwingVectorEnv
from nms_gym.evaluation import neutral_action
from nms_gym.neural.command import COMMAND_HIGH as ACTION_HIGH
from nms_gym.neural.command import COMMAND_LOW as ACTION_LOW
from nms_gym.tasks import observation_bounds, reward_total
from nms_gym.tasks.hip_swing import OBSERVATIONS, REWARD_TERMS

IDS = list(nms_gym.ENV_VARIANTS)
CONSTANT = neutral_action()


def to_normalised(command: np.ndarray) -> np.ndarray:
    return 2.0 * (np.asarray(command) - ACTION_LOW) / (ACTION_HIGH - ACTION_LOW) - 1.0


@pytest.mark.parametrize("env_id", IDS)
def test_checkers_pass_with_zero_warnings(env_id):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warnings.simplefilter("ignore", ResourceWarning)  # (files left open by other tests, collected here)
        check_env(env.unwrapped)  # includes the render checks of both declared modes
        sb3_check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.close()


def test_v0_ids_get_gymnasiums_out_of_date_notice():
    """v0 stays registered unchanged; Gymnasium itself tells whoever makes it that v1 exists (its convention)."""
    with pytest.warns(DeprecationWarning, match="HipSwing-v0 is out of date.*v1"):
        gym.make("nms_gym/HipSwing-v0").close()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym.make("nms_gym/HipSwing-v1").close()


def _rollout(env, seed, n, rng_seed=0):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(rng_seed)
    out = [(obs, info)]
    for _ in range(n):
        out.append(env.step(rng.uniform(-1, 1, 4).astype(np.float32)))
    return out


@pytest.mark.parametrize("env_id", ["nms_gym/HipSwing-v1", "nms_gym/HipSwing-PD-severe-v1", "nms_gym/Walk-v0"])
def test_seeded_determinism(env_id):
    a = _rollout(gym.make(env_id), 123, 60)
    b = _rollout(gym.make(env_id), 123, 60)
    c = _rollout(gym.make(env_id), 124, 60)
    for x, y in zip(a, b, strict=True):
        for u, v in zip(x, y, strict=True):
            assert gym.utils.env_checker.data_equivalence(u, v)
    assert not np.array_equal(a[0][0], c[0][0])  # a different seed gives a different episode


@pytest.mark.parametrize(("env_id", "kwargs"), [("nms_gym/HipSwing-PD-moderate-v1", {}),
                                               ("nms_gym/Walk-v0", {"push_force_n": 100.0, "push_interval_s": 0.5})])
def test_pickle_round_trip_continues_identically(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    env.reset(seed=5)
    for _ in range(30):
        env.step(CONSTANT)
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(30):
        o1, r1, *_ = env.step(CONSTANT)
        o2, r2, *_ = clone.step(CONSTANT)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2


def test_sb3_vecenv_adapter():
    from stable_baselines3.common.vec_env import VecEnv

    from nms_gym.envs.sb3 import SB3VecEnv

    with pytest.raises(ValueError, match="SameStep"):
        SB3VecEnv(HipSwingV1VectorEnv(num_envs=2, max_episode_steps=10))  # NEXT_STEP: not SB3's convention
    venv = SB3VecEnv(HipSwingV1VectorEnv(num_envs=2, max_episode_steps=10, autoreset_mode="SameStep"))
    assert isinstance(venv, VecEnv) and venv.num_envs == 2
    venv.seed(3)
    obs = venv.reset()
    assert obs.shape == (2, 28)
    for _ in range(10):
        obs, _rew, done, infos = venv.step(np.tile(CONSTANT, (2, 1)))
    assert done.all() and infos[0]["TimeLimit.truncated"] and infos[0]["terminal_observation"].shape == (28,)
    assert "clinical_hip_rom_rad" in infos[1]


def test_reward_terms_sum_exactly_and_info_units():
    env = gym.make("nms_gym/HipSwing-v1")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        a = rng.uniform(-1, 1, 4).astype(np.float32)
        _, r, _, _, info = env.step(a)
        total = 0.0
        for k in REWARD_TERMS:
            total = total + info[k]
        assert r == total
        np.testing.assert_allclose(
            info["command"], ACTION_LOW + (a.astype(np.float64) + 1) / 2 * (ACTION_HIGH - ACTION_LOW)
        )
        assert -4.0 <= r <= 0.0
        for k in ("hip_angle", "knee_angle", "ankle_angle"):
            assert isinstance(info[k], float) and abs(info[k]) < np.pi


def test_compiled_observation_and_reward_match_their_numpy_definitions():
    """The per-step compiled paths (observation gather, reward terms) against the documented numpy definitions."""
    scale, low, high = observation_bounds(OBSERVATIONS)

    def normalise_observation(physical):
        return np.clip(physical / scale, low, high).astype(np.float32)

    env = gym.make_vec("nms_gym/HipSwing-PD-moderate-v1", num_envs=3, vectorization_mode="vector_entry_point")
    obs, _ = env.reset(seed=5)
    eng = env.unwrapped.engine
    rng = np.random.default_rng(1)
    w = eng.task.params
    for _ in range(120):
        prev = eng.prev_action.copy()
        a = rng.uniform(-1.5, 1.5, (3, 4))  # also outside [-1, 1]: clipped
        obs, r, _, _, info = env.step(a)
        st, task, j = eng.state, eng.task.kernel_state, eng.task.joints
        fl, ex = eng.task.flexor, eng.task.extensor
        fmax = [task.fmax_flexor, task.fmax_extensor]
        period = np.where(np.isfinite(task.period_est), task.period_est, 0.0)
        phys = np.concatenate(
            [st.y[:, j], st.y[:, [9 + j[0], 9 + j[1], 9 + j[2]]], st.y[:, 50:54], st.layers[:, 0, 0:4],
             st.y[:, [34 + fl, 34 + ex]], st.y[:, [18 + fl, 18 + ex]], st.forces[:, [fl, ex]] / fmax,
             task.target, period[:, None], task.amp_est[:, None], eng.prev_action],
            axis=1,
        )  # fmt: skip
        assert phys.shape[1] == len(OBSERVATIONS)
        np.testing.assert_array_equal(obs, normalise_observation(phys))
        clipped = np.clip(a, -1.0, 1.0)
        np.testing.assert_array_equal(eng.prev_action, clipped)
        pt, at = task.target[:, 0], task.target[:, 1]  # the formulas of the nms_gym.tasks docstring
        perr = np.where(np.isfinite(task.period_est), np.abs(task.period_est - pt) / pt, 1.0)
        terms = {
            "reward_period": -w.w_period * np.minimum(perr, 1.0),
            "reward_amplitude": -w.w_amplitude * np.minimum(np.abs(task.amp_est - at) / at, 1.0),
            "reward_effort": -w.w_effort * np.mean(st.u[:, [fl, ex]] ** 2, axis=1),
            "reward_smooth": -w.w_smooth * np.mean((clipped - prev) ** 2, axis=1) / 4.0,
        }
        for k in REWARD_TERMS:
            np.testing.assert_array_equal(info[k], terms[k])
        np.testing.assert_array_equal(r, reward_total(terms, REWARD_TERMS))


def test_episode_end_truncates_and_reports_clinical_metrics():
    env = gym.make("nms_gym/HipSwing-v1")
    env.reset(seed=2)
    for k in range(nms_gym.EPISODE_STEPS):
        _, _, term, trunc, info = env.step(CONSTANT)
        assert not term
        if k < nms_gym.EPISODE_STEPS - 1:
            assert not trunc and "clinical_hip_rom_rad" not in info
    assert trunc
    # the paper's constant command: a 1.154 s swing of about 1.0 rad (-0.52 .. +0.50), perfectly regular
    assert info["clinical_swing_period_s"] == pytest.approx(1.154, rel=0.01)
    assert 0.95 < info["clinical_hip_rom_rad"] < 1.1
    assert info["clinical_cycle_time_cv"] < 0.01 and info["clinical_n_cycles"] >= 12  # 17 s after the 3 s warm-up


def test_bad_actions_and_arguments():
    env = gym.make("nms_gym/HipSwing-v1")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action: non-finite"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0], dtype=np.float32))
    with pytest.raises(ValueError, match=r"action: expected shape \(4,\)"):
        env.step(np.zeros(3, dtype=np.float32))
    venv = HipSwingV1VectorEnv(num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="action: non-finite"):
        venv.step(np.full((2, 4), np.inf))
    with pytest.raises(ValueError, match=r"impairment|profile"):
        HipSwingV1Env(impairments="parkinsons-ish")
    with pytest.raises(ValueError, match="control_dt"):
        HipSwingV1Env(control_dt=0.0125)
    with pytest.raises(ValueError, match="render_mode"):
        HipSwingV1Env(render_mode="ascii")
    with pytest.raises(Exception, match="w_effrt"):
        HipSwingV1Env(task={"w_effrt": 1.0})
    with pytest.raises(ValueError, match="w_period: expected a finite number"):
        HipSwingV1Env(task={"w_period": float("nan")})
    with pytest.raises(ValueError, match="control_dt"):
        HipSwingV1Env(control_dt="0.02")
    with pytest.raises(ValueError, match="substep"):
        HipSwingV1Env(substep=-1.0)
    with pytest.raises(ValueError, match="network: 'walk' is a free body"):  # no fall check in the hip swing
        HipSwingV1Env(task={"network": "walk"})
    with pytest.raises(ValueError, match="network: 'walk' is a free body"):
        gym.make("nms_gym/DBS-v1", task={"network": "walk"})
    with pytest.raises(gym.error.ResetNeeded, match="reset"):  # the raw env, as the vector env
        HipSwingV1Env().step(np.zeros(4, dtype=np.float32))


def test_rgb_array_render():
    env = gym.make("nms_gym/HipSwing-v1", render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    for _ in range(10):
        env.step(CONSTANT)
    f1 = env.render()
    assert f0.shape == (480, 480, 3) and f0.dtype == np.uint8 and not np.array_equal(f0, f1)
    assert env.metadata["render_fps"] == 50
    env.close()
    env.close()


def test_the_walker_is_rendered_with_the_camera_on_the_trunk_and_the_ground():
    env = gym.make("nms_gym/Walk-v0", render_mode="rgb_array")
    env.reset(seed=0)
    neutral = env.unwrapped.engine.task.command.neutral_action.astype(np.float32)
    frames = []
    for k in range(150):  # 3 s: the walker moves about 3.4 m, more than the 2.4-m wide window
        env.step(neutral)
        if k % 50 == 49:
            frames.append(env.render())
    hip_x = env.unwrapped.engine.state.y[0, 0]
    assert hip_x > 2.5
    for f in frames:
        dark = (f.astype(int).sum(axis=2) < 300)  # the figure's dark segments
        cols = np.flatnonzero(dark[:400].any(axis=0))
        assert cols.size and 120 < cols.mean() < 360, "the figure stays in the middle: the camera follows"
        ground = f[440:480]  # the ground band at the bottom: drawn, and its tick marks scroll with the motion
        assert ground.std() > 5
    assert not np.array_equal(frames[0][440:], frames[-1][440:])


@pytest.mark.slow
@pytest.mark.parametrize("env_id", IDS)
def test_extreme_random_actions_stay_finite(env_id):
    """10^5 env steps per id (100 envs x 1000 steps) of random ±1 corner actions: no numerical failure, finite
    observations, rewards and info values. (A walker falls under such commands: its episodes end by their physical
    events and the sub-envs autoreset.)"""
    n = 100
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    shape = (n, *venv.single_action_space.shape)
    own = venv.unwrapped.engine.task.terminations
    falls = 0
    for _ in range(1000):
        a = rng.choice([-1.0, 1.0], size=shape).astype(np.float32)
        obs, rew, term, _trunc, info = venv.step(a)
        if term.any():
            reasons = set(info["termination"][term])
            assert own and reasons <= set(own), info.get("failure")
            falls += int(term.sum())
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
        for k, v in info.items():
            if isinstance(v, np.ndarray) and v.dtype.kind == "f":
                assert np.all(np.isfinite(v)) or k.startswith(("clinical_", "failure")), k
    assert falls == 0 or own


def _hip_traces(cls, impairments, action, n=3, steps=3000, seed=11):
    venv = cls(num_envs=n, impairments=impairments)
    venv.reset(seed=seed)
    hips = []
    for _ in range(steps):
        _, _, _, _, info = venv.step(np.tile(action, (n, 1)))
        hips.append(info["hip_angle"].copy())
    return np.arange(1, steps + 1) * 0.02, np.array(hips).T


@pytest.mark.slow
@pytest.mark.parametrize("cls", [HipSwingV1VectorEnv, HipSwingVectorEnv], ids=["v1", "v0"])
def test_parkinsonian_direction_under_the_same_constant_command(cls):
    """Moderate PD: hip ROM -10..-30 % vs healthy and a higher cycle-time CV (the literature's direction); v1 with its
    network's calibration (``impairments/calibrations/hip_swing_v1.toml``), v0 with ``magnitudes.toml``."""
    from nms_gym.metrics import clinical_metrics

    def metrics(impairments):
        t, hips = _hip_traces(cls, impairments, CONSTANT)
        ms = [clinical_metrics(t, h, t_from=10.0) for h in hips]
        return {k: float(np.mean([m[k] for m in ms])) for k in ms[0]}

    healthy, moderate = metrics(None), metrics("moderate")
    rom_change = moderate["hip_rom_rad"] / healthy["hip_rom_rad"] - 1.0
    assert -0.30 <= rom_change <= -0.10, rom_change
    assert moderate["cycle_time_cv"] > healthy["cycle_time_cv"] + 0.01


@pytest.mark.slow
@pytest.mark.parametrize(("cls", "swing_factor"), [(HipSwingV1VectorEnv, None), (HipSwingVectorEnv, 1.1)],
                         ids=["v1", "v0"])  # fmt: skip
def test_tremor_adds_power_at_4_to_6_hz(cls, swing_factor):
    """Resting tremor: 4-6 Hz hip-velocity power dominates at rest (alpha_MLR = 0). During the swing it rises on v0;
    on v1 it does not: v1's healthy swing has 4-6 Hz content of its own (the kinks of its orbit) and the gated
    moderate tremor smooths more of it than it adds (0.79x; above the healthy power only from 0.2 exc; README)."""
    from nms_gym.metrics import band_power

    rest = to_normalised(np.array([0.0, 10.0, 0.0, 0.0])).astype(np.float32)
    cases = [(rest, 1e6)] + ([(CONSTANT, swing_factor)] if swing_factor else [])
    for action, factor in cases:
        powers = {}
        for imp in (None, "tremor"):
            t, hips = _hip_traces(cls, imp, action, steps=1500)
            late = t > 5.0
            vel = np.gradient(hips[:, late], 0.02, axis=1)
            powers[imp] = np.mean([band_power(t[late], v, (4.0, 6.0)) for v in vel])
        assert powers["tremor"] > factor * powers[None], (powers, factor)


@pytest.mark.parametrize("limit", [7, 60, 1000, 1013])
def test_episode_metrics_at_any_time_limit_through_the_wrapper(limit):
    """``EpisodeMetrics(gym.make(id, max_episode_steps=N))``: the step that the TimeLimit truncates, and only it,
    carries the episode metrics, for limits below, at and above the registered 1000 (no stack inspection: the
    wrapper sees ``truncated``)."""
    from nms_gym.envs import EpisodeMetrics

    env = EpisodeMetrics(gym.make("nms_gym/HipSwing-v1", max_episode_steps=limit))
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # (the env's own episode_steps is off under the wrapper: no warning past 1000)
        for k in range(limit):
            _, _, term, trunc, info = env.step(CONSTANT)
            assert not term
            assert trunc == (k == limit - 1)
            assert ("clinical_hip_rom_rad" in info) == (k == limit - 1), k
    assert info["clinical_n_cycles"] >= 0 and "termination" not in info
    np.testing.assert_equal(info["clinical_hip_rom_rad"], env.unwrapped.engine.end_info(0)["clinical_hip_rom_rad"])
    if limit > 200:  # (a 7-step episode is all warm-up: NaN)
        assert 0.5 < info["clinical_hip_rom_rad"] < 1.5


def test_episode_metrics_at_the_envs_own_episode_steps():
    """Without the wrapper the env puts the metrics into the info of its ``episode_steps``'th step (the registration's
    1000 under ``gym.make(id)``), and warns once when the episode goes on past it (a longer TimeLimit)."""
    env = gym.make("nms_gym/HipSwing-v1")
    assert env.unwrapped.episode_steps == env.spec.max_episode_steps == 1000
    bare = HipSwingV1Env(episode_steps=30)  # no TimeLimit around it: its own episode_steps
    bare.reset(seed=0)
    infos = [bare.step(CONSTANT)[4] for _ in range(30)]
    assert "clinical_hip_rom_rad" in infos[-1] and "clinical_hip_rom_rad" not in infos[-2]
    with pytest.warns(UserWarning, match="past episode_steps = 30.*EpisodeMetrics"):
        bare.step(CONSTANT)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bare.step(CONSTANT)  # (once)
