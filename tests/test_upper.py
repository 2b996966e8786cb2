"""The basal ganglia as the upper controller (issue 16): dopamine alone gives hypokinetic, variable movement;
``nms_gym/DBS-v1``: 130 Hz stimulation suppresses beta, 20 Hz does not; per-env noise streams; bad arguments."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import nms_gym  # noqa: F401
from nms_gym.bg import BGCircuit, BGParams
from nms_gym.engine import Engine, EngineConfig
from nms_gym.tasks import reward_total
from nms_gym.tasks.dbs import REWARD_TERMS

N, STEPS, LATE = 4, 1500, 1000  # 30 s per row, judged over the last 10 s


def _run(task, action_phys=None, steps=STEPS, **cfg):
    eng = Engine(N, EngineConfig(task=task, control_dt=0.02, **cfg))
    eng.reset_rows(np.arange(N), [np.random.default_rng(s) for s in range(N)])
    if action_phys is None:
        a = np.zeros((N, eng.action_dim))
    else:
        a = np.tile(eng.upper.to_normalised(action_phys), (N, 1))
    hip, beta, alpha = [], [], []
    for k in range(steps):
        terms, reward, code = eng.advance(a)
        assert not code.any()
        if k >= LATE:
            hip.append(eng.state.y[:, 3].copy())
            beta.append(np.sqrt(eng.upper.outputs()["beta_power"]))
            alpha.append(eng.command[:, 0, 2].copy())
    hip = np.array(hip)
    return {"ptp": float(np.ptp(hip, axis=0).mean()), "beta": float(np.mean(beta)),
            "alpha_sd": float(np.std(alpha)), "engine": eng, "terms": terms, "reward": reward}  # fmt: skip


@pytest.fixture(scope="module")
def healthy_and_depleted():
    return {d: _run("hip_swing_v1", upper_controller="bg", dopamine=d) for d in (1.0, 0.1)}


def test_dopamine_loss_alone_gives_a_smaller_more_variable_swing_and_beta(healthy_and_depleted):
    h, d = healthy_and_depleted[1.0], healthy_and_depleted[0.1]
    assert h["ptp"] == pytest.approx(1.02, abs=0.01)  # the healthy BG gives the paper's command: v1's swing
    assert d["ptp"] < 0.8 * h["ptp"]  # hypokinesia: measured 0.74 vs 1.02 rad
    assert h["beta"] < 1.0 and d["beta"] > 3.0  # the electrode's beta RMS: measured 0.56 vs 5.6 spikes/s
    assert d["alpha_sd"] > 5 * h["alpha_sd"]  # the beta fluctuation passes into the command: variability


def test_healthy_bg_observation_and_info(healthy_and_depleted):
    eng = healthy_and_depleted[1.0]["engine"]
    assert eng.action_dim == 2 and len(eng.observations) == 28 + 5
    info = eng.info()
    assert info["bg_gpi"].shape == (N, 2) and np.all(info["bg_dopamine"] == 1.0)
    assert info["command"].shape == (N, 2)  # the agent's action: cortical rates (spikes/s), 20 = tonic
    np.testing.assert_allclose(info["command"], 20.0)
    assert np.allclose(info["effective_command"][:, 1], 10.0, atol=0.05)  # sigma_s stays near the paper's 10


@pytest.fixture(scope="module")
def dbs_runs():
    return {name: _run("dbs", a) for name, a in (("off", [0.0, 130.0]), ("130", [0.5, 130.0]), ("20", [0.5, 20.0]))}


def test_130_hz_dbs_suppresses_beta_and_20_hz_does_not(dbs_runs):
    off, hf, lf = dbs_runs["off"]["beta"], dbs_runs["130"]["beta"], dbs_runs["20"]["beta"]
    # the task's beta_ref_rms, 5.6 spikes/s; bursty beta: a 10-s window of one row has sd 0.7-1.0 spikes/s, so the
    # mean of 4 rows has sd ~0.5 (measured 7.0 here; 5.4-6.1 over 16 rows and 60 s)
    assert off == pytest.approx(5.6, abs=1.6)
    assert hf < 0.3 * off  # 130 Hz at amplitude 0.5: RMS 1.1, power suppressed by 95 %
    assert lf > 0.95 * off  # 20 Hz: no better than off (the same run, measured)
    restored = (dbs_runs["130"]["ptp"] - dbs_runs["off"]["ptp"]) / (1.02 - dbs_runs["off"]["ptp"])
    assert restored >= 0.5  # movement: measured 0.91 vs 0.74 rad (healthy 1.02), 59 % of the deficit


def test_dbs_reward_terms_and_energy(dbs_runs):
    r = dbs_runs["130"]
    eng, terms = r["engine"], r["terms"]
    np.testing.assert_array_equal(r["reward"], reward_total(terms, REWARD_TERMS))
    np.testing.assert_allclose(terms["reward_energy"], -0.5 * 0.5**2 * 130.0 / 130.0)
    info = eng.info()
    np.testing.assert_allclose(info["dbs_amplitude"], 0.5)
    np.testing.assert_allclose(info["dbs_frequency"], 130.0)
    m = eng.task.episode_metrics(0, int(eng.steps[0]))
    assert m["stimulation_energy"] == pytest.approx(0.25) and m["dbs_frequency_hz"] == pytest.approx(130.0)
    assert m["beta_rms"] < 5.0 and m["n_cycles"] >= 10


def test_dbs_env_episode_end_carries_the_metrics():
    from nms_gym.envs import EpisodeMetrics

    env = EpisodeMetrics(gym.make("nms_gym/DBS-v1", max_episode_steps=150))
    env.reset(seed=3)
    for _ in range(150):
        *_, trunc, info = env.step(np.array([0.0, 0.3], dtype=np.float32))  # 130 Hz at amplitude 0.5
    assert trunc and info["clinical_dbs_frequency_hz"] == pytest.approx(130.0)
    assert np.isfinite(info["clinical_beta_rms"])


def test_per_env_noise_streams_make_a_batch_equal_its_rows():
    p = BGParams(dopamine=0.2)
    batch = BGCircuit(p, n_envs=3, noise_streams="per_env", band=(13, 30))
    batch.reset(noise_seeds=[5, 6, 7])
    singles = [BGCircuit(p, n_envs=1, noise_streams="per_env", band=(13, 30)) for _ in range(3)]
    for s, seed in zip(singles, (5, 6, 7), strict=True):
        s.reset(noise_seeds=[seed])
    for _ in range(50):
        g = batch.step(dbs_amplitude=np.array([0.0, 0.5, 0.2]), dbs_frequency=np.array([130.0, 130.0, 60.0]))
        for i, s in enumerate(singles):
            np.testing.assert_array_equal(g[i], s.step(dbs_amplitude=[0.0, 0.5, 0.2][i],
                                                       dbs_frequency=[130.0, 130.0, 60.0][i])[0])  # fmt: skip
    np.testing.assert_array_equal(batch.band_power, np.concatenate([s.band_power for s in singles]))
    with pytest.raises(ValueError, match="noise_seeds: only with noise_streams='per_env'"):
        BGCircuit(p).reset(noise_seeds=[1])
    with pytest.raises(ValueError, match="noise_streams"):
        BGCircuit(p, noise_streams="each")
    with pytest.raises(ValueError, match="band"):
        BGCircuit(p, band=(30, 13))


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"dopamine": 0.5}, "dopamine: only with upper_controller='bg'"),
    ({"upper_controller": "bg", "dopamine": 1.5}, r"dopamine: expected a number in \[0, 1\]"),
    ({"upper_controller": "bg", "dopamine": float("nan")}, "dopamine"),
    ({"upper_controller": "cortex"}, "upper_controller: expected one of"),
])  # fmt: skip
def test_bad_upper_controller_arguments_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("nms_gym/HipSwing-v1", **kwargs)


def test_dbs_needs_the_basal_ganglia():
    with pytest.raises(ValueError, match="upper_controller: task 'dbs' needs 'bg', got 'agent'"):
        gym.make("nms_gym/DBS-v1", upper_controller="agent")
    env = gym.make("nms_gym/DBS-v1", dopamine=0.4)
    env.reset(seed=0)
    assert env.unwrapped.engine.upper.dopamine == 0.4
