"""The native vector env in Gymnasium's conventions: the three autoreset modes and the info layout, bit for bit
against Gymnasium's own ``SyncVectorEnv`` of single envs, and Gymnasium's vector wrappers running on it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode

import nms_gym  # noqa: F401
from nms_gym.envs import DBSVectorEnv, EpisodeMetrics, HipSwingV1VectorEnv, WalkVectorEnv

N, STEPS, LIMIT = 3, 95, 40  # 95 steps of 40-step episodes: two autoresets per sub-env


def _pair(env_id: str, mode: AutoresetMode, limit: int = LIMIT, **kwargs):
    native = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", autoreset_mode=mode,
                          max_episode_steps=limit, **kwargs)  # fmt: skip
    sync = gym.make_vec(env_id, num_envs=N, vectorization_mode="sync", max_episode_steps=limit,
                        vector_kwargs={"autoreset_mode": mode}, wrappers=[EpisodeMetrics], **kwargs)  # fmt: skip
    return native, sync


def _same(a, b) -> bool:
    """Gymnasium's ``data_equivalence(exact=True)``, with NaN equal to NaN (undefined episode metrics are NaN)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, tuple | list):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        if not (isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape):
            return False
        if a.dtype == object:
            return all(_same(x, y) for x, y in zip(a, b, strict=True))
        return bool(np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"))
    if isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b):
        return True
    return data_equivalence(a, b, exact=True)


def _assert_same(a, b, what):
    assert _same(a, b), what


CASES = {
    "v1": ("nms_gym/HipSwing-v1", {}),
    "PD-severe-v1": ("nms_gym/HipSwing-PD-severe-v1", {}),
    "v1-basal-ganglia": ("nms_gym/HipSwing-v1", {"upper_controller": "bg", "dopamine": 0.2}),  # per-env BG noise
    "DBS-v1": ("nms_gym/DBS-v1", {}),  # stimulation re-timed per env at its reset
    "Walk-v0-pushed": ("nms_gym/Walk-v0", {"push_force_n": 200.0, "push_interval_s": 0.3}),  # split control steps
    "Walk-v0-per-leg-aid": ("nms_gym/Walk-v0", {"command_mode": "per_leg", "aid": 0.2}),  # falls: terminations
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_native_equals_sync_vector_env_bit_for_bit(case, mode):
    env_id, kwargs = CASES[case]
    native, sync = _pair(env_id, mode, **kwargs)
    assert isinstance(native.unwrapped, HipSwingV1VectorEnv | DBSVectorEnv | WalkVectorEnv)
    assert native.autoreset_mode == mode == native.metadata["autoreset_mode"]
    out_n, out_s = native.reset(seed=7), sync.reset(seed=7)
    _assert_same(out_n, out_s, "reset")
    rng = np.random.default_rng(1)
    ends = 0
    for k in range(STEPS):
        a = rng.uniform(-1, 1, native.action_space.shape).astype(np.float32)
        obs_n, r_n, te_n, tr_n, info_n = native.step(a)
        obs_s, r_s, te_s, tr_s, info_s = sync.step(a)
        for name, x, y in (("obs", obs_n, obs_s), ("reward", r_n, r_s), ("terminated", te_n, te_s),
                           ("truncated", tr_n, tr_s)):  # fmt: skip
            np.testing.assert_array_equal(x, y, err_msg=f"{name} at step {k}")
            assert x.dtype == y.dtype, name
        _assert_same(info_n, info_s, f"info at step {k}: {sorted(info_n)} vs {sorted(info_s)}")
        ends += int((te_n | tr_n).sum())
    assert ends >= 2 * N
    if mode == AutoresetMode.NEXT_STEP:  # the step after the end: reset obs, reward 0, the reset info
        assert "final_info" not in info_n


@pytest.mark.parametrize(("env_id", "kwargs"), [("nms_gym/HipSwing-v1", {}), ("nms_gym/Walk-v0", {"aid": 0.3})])
def test_disabled_mode_needs_masked_resets_and_equals_sync(env_id, kwargs):
    native, sync = _pair(env_id, AutoresetMode.DISABLED, limit=30, **kwargs)
    _assert_same(native.reset(seed=3), sync.reset(seed=3), "reset")
    rng = np.random.default_rng(2)
    for k in range(70):
        a = rng.uniform(-1, 1, (N, 4)).astype(np.float32)
        out_n, out_s = native.step(a), sync.step(a)
        _assert_same(out_n, out_s, f"step {k}")
        done = out_n[2] | out_n[3]
        if done.any():
            with pytest.raises(gym.error.ResetNeeded, match="reset_mask"):
                native.step(a)
            mask = done.copy()
            _assert_same(native.reset(options={"reset_mask": mask}), sync.reset(options={"reset_mask": mask}),
                         f"masked reset at step {k}")  # fmt: skip


def test_info_layout_is_gymnasiums():
    venv = gym.make_vec("nms_gym/HipSwing-v1", num_envs=2, vectorization_mode="vector_entry_point",
                        max_episode_steps=5)  # fmt: skip
    _, info = venv.reset(seed=0)
    assert all(f"_{k}" in info for k in info if not k.startswith("_"))
    assert "reward_period" not in info  # (a reset has no reward terms)
    a = np.zeros((2, 4), dtype=np.float32)
    for _ in range(5):
        _, _, _, trunc, info = venv.step(a)
    assert trunc.all() and info["_clinical_hip_rom_rad"].all() and "termination" not in info  # truncated, metrics
    _, r, te, tr, info = venv.step(a)  # NEXT_STEP: the reset step
    assert (r == 0).all() and not (te | tr).any() and "reward_period" not in info  # every row was reset
    assert info["command"].shape == (2, 4) and info["_command"].all()


def test_gymnasium_vector_wrappers_run_on_the_native_env():
    from gymnasium.wrappers.vector import (
        ClipAction,
        NormalizeObservation,
        NormalizeReward,
        RecordEpisodeStatistics,
        TransformObservation,
    )

    venv = gym.make_vec("nms_gym/HipSwing-v1", num_envs=2, vectorization_mode="vector_entry_point",
                        max_episode_steps=20)  # fmt: skip
    space = venv.single_observation_space
    doubled = gym.spaces.Box(2 * space.low, 2 * space.high, dtype=np.float32)
    venv = TransformObservation(venv, lambda o: 2.0 * o, single_observation_space=doubled)
    venv = NormalizeObservation(venv)
    venv = NormalizeReward(venv)
    venv = ClipAction(venv)
    venv = RecordEpisodeStatistics(venv)
    venv.reset(seed=0)
    episodes = 0
    for _ in range(45):
        obs, r, _, _, info = venv.step(np.full((2, 4), 3.0, dtype=np.float32))  # clipped to 1
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(r))
        if "episode" in info:
            episodes += int(info["_episode"].sum())
            assert np.all(info["episode"]["l"][info["_episode"]] == 20)
    assert episodes == 4


def test_reset_options_and_autoreset_mode_are_checked():
    from nms_gym.envs import HipSwingV1VectorEnv

    with pytest.raises(ValueError, match="autoreset_mode"):
        HipSwingV1VectorEnv(num_envs=2, autoreset_mode="sometimes")
    venv = HipSwingV1VectorEnv(num_envs=2, autoreset_mode="same_step")
    assert venv.autoreset_mode == AutoresetMode.SAME_STEP
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": [True, False]})
    with pytest.raises(ValueError, match="unknown key"):
        venv.reset(options={"mask": np.ones(2, dtype=bool)})
    with pytest.raises(gym.error.ResetNeeded, match="never reset"):
        venv.step(np.zeros((2, 4)))
