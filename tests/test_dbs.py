"""``nms_gym/DBS-v1`` against nothing: constant stimulations, the electrode observation, and the baselines.

The regression grid evaluates every constant (amplitude, frequency) of a grid on the env itself, with the seeds paired
(the same episodes for every constant): stimulation at <= 2 Hz may not beat no stimulation by more than 5 % of the
return (a DBS that works without pulses is a model defect), and no constant may beat the published agent
(``docs/dbs_agents/results.json``). The same grid pins the env's frequency response and the movement it restores.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import nms_gym  # noqa: F401
from nms_gym import evaluation as ev
from nms_gym.tasks.dbs import N_LFP, OBSERVATIONS

ROOT = Path(__file__).resolve().parents[1]
AMPLITUDES = (0.1, 0.25, 0.5, 0.75, 1.0)
FREQUENCIES = (0.5, 1.0, 2.0, 10.0, 20.0, 50.0, 80.0, 130.0, 160.0, 185.0, 200.0)
EPISODES = 8  # the agents' evaluation episodes (EVAL_SEED 10000 + 0..7): paired with the published agent
HEALTHY_ROM = 1.02  # rad, the task's amplitude_ref (the healthy swing)


@pytest.fixture(scope="module")
def grid() -> dict:
    settings = [(0.0, 130.0)] + [(a, f) for a in AMPLITUDES for f in FREQUENCIES]
    res = ev.evaluate_constants(np.stack([ev.dbs_action(a, f) for a, f in settings]), "nms_gym/DBS-v1", EPISODES)
    return {s: r["mean"] for s, r in zip(settings, res, strict=True)}


def _published_agent_return() -> float:
    table = json.loads((ROOT / "docs" / "dbs_agents" / "results.json").read_text())
    seeds = table["DBS-v1"]["ppo"]["seeds"]
    return float(np.mean([s["return"] for s in seeds]))


def test_no_constant_without_high_frequency_pulses_beats_no_stimulation(grid) -> None:
    off = grid[(0.0, 130.0)]["return"]
    for (a, f), m in grid.items():
        if f <= 2.0:
            assert m["return"] <= off + 0.05 * abs(off), (a, f, m["return"], off)


def test_no_constant_beats_the_published_agent(grid) -> None:
    agent = _published_agent_return()
    best = max(grid.items(), key=lambda kv: kv[1]["return"])
    assert best[1]["return"] < agent, (best[0], best[1]["return"], agent)


def test_the_env_frequency_response_and_the_movement_it_restores(grid) -> None:
    """Beta power (the electrode's RMS squared) and the hip's ROM deficit restored, relative to no stimulation:
    <= 50 Hz suppresses <= 30 % and restores <= 10 % (measured <= 5 % and <= 1 %), 20 Hz changes nothing,
    130-185 Hz from amplitude 0.25 suppresses >= 90 % and 130 Hz restores >= 50 % of the deficit (52-61 %)."""
    off = grid[(0.0, 130.0)]
    for (a, f), m in grid.items():
        if a == 0.0:
            continue
        suppression = 1.0 - (m["clinical_beta_rms"] / off["clinical_beta_rms"]) ** 2
        rom0 = off["clinical_hip_rom_rad"]
        restored = (m["clinical_hip_rom_rad"] - rom0) / (HEALTHY_ROM - rom0)
        if f <= 50.0:
            assert suppression <= 0.30 and restored <= 0.10, (a, f, suppression, restored)
        if f == 20.0:
            assert abs(suppression) <= 0.02, (a, f, suppression)
        if 130.0 <= f <= 185.0 and a >= 0.25:
            assert suppression >= 0.90, (a, f, suppression)
        if f == 130.0 and a >= 0.25:
            assert restored >= 0.50, (a, f, restored)


def test_the_shipped_best_constant_is_the_grids_best(grid) -> None:
    best = max(grid.items(), key=lambda kv: kv[1]["return"])[0]
    chosen = grid[(0.25, 160.0)]["return"]
    assert chosen >= grid[best]["return"] - 0.03 * abs(chosen), (best, grid[best]["return"], chosen)


# ---------------------------------------------------------------------------------------------------------------------
# the observation: an electrode window, not population rates
def test_the_observation_is_an_electrode_with_latency_and_blanking() -> None:
    names = [o.name for o in OBSERVATIONS]
    assert not {"STN", "GPi", "beta_rms"} & set(names)
    assert len(names) == 6 + N_LFP and names[4 : 4 + N_LFP] == [f"lfp_{k}" for k in range(N_LFP)]
    env = gym.make("nms_gym/DBS-v1")
    env.reset(seed=1)
    eng = env.unwrapped.engine
    up = eng.upper
    k0 = names.index("lfp_0")
    samples = []  # the electrode's band-passed samples, every control step
    act = ev.dbs_action(0.5, 130.0)
    for _ in range(40):
        obs, *_ = env.step(act)
        samples.append(np.array(up.circuit.sensed_view[:, 0]))
    lfp = np.concatenate(samples)  # 1-ms samples, the newest last
    window = obs[k0 : k0 + N_LFP] * OBSERVATIONS[k0].scale
    # newest shown = the sample 20 ms (the latency) before the newest; 10 ms apart, oldest first
    newest = lfp.size - 1 - 20
    expected = lfp[newest - 10 * np.arange(N_LFP)[::-1]]
    np.testing.assert_allclose(window, np.clip(expected, -50.0, 50.0).astype(np.float32), rtol=1e-5, atol=1e-5)
    env.close()


def test_blanking_holds_the_electrode_sample_after_each_pulse() -> None:
    from nms_gym.bg import BGCircuit, BGParams

    held = {}
    for blank in (0.0, 0.002):
        c = BGCircuit(BGParams(dopamine=0.1), dt=0.001, seed=0, band=(13.0, 30.0), blank_s=blank)
        for _ in range(20):
            c.step(dbs_amplitude=0.5, dbs_frequency=100.0)
        held[blank] = c._stim[2:, 0].copy()  # the state's held value and blanking steps left
        held[f"{blank}_power"] = float(c.band_power[0])
    assert held[0.0][1] == 0.0
    assert held["0.0_power"] != held["0.002_power"]  # the blanked electrode differs from the clean one
    with pytest.raises(ValueError, match="blank_s"):
        BGCircuit(BGParams(), dt=0.001, blank_s=0.0015, band=(13.0, 30.0))


# ---------------------------------------------------------------------------------------------------------------------
# the baselines
@pytest.mark.parametrize("name", ["single_threshold_baseline", "dual_threshold_baseline", "pid_baseline"])
def test_adaptive_baselines_stimulate_on_beta_and_stay_in_range(name: str) -> None:
    policy = ev.baselines("nms_gym/DBS-v1")[name]
    k = [o.name for o in OBSERVATIONS].index("lfp_beta_rms")
    quiet = np.zeros((2, len(OBSERVATIONS)), dtype=np.float32)
    loud = quiet.copy()
    loud[:, k] = 1.0  # 10 spikes/s, above every threshold (the unstimulated level is 5.6)
    a_quiet = np.array([policy(quiet) for _ in range(30)])[-1]
    a_loud = np.array([policy(loud) for _ in range(30)])[-1]
    assert a_quiet.shape == (2, 2) and np.all(np.abs(a_loud) <= 1.0)
    assert np.all(a_loud[:, 0] > a_quiet[:, 0])  # stimulates harder when beta is high
    np.testing.assert_allclose(a_loud[:, 1], ev.dbs_action(0.5, 130.0)[1])  # at 130 Hz


def test_dbs_action_round_trips_and_names_bad_settings() -> None:
    np.testing.assert_allclose(ev.dbs_action(0.5, 130.0), [0.0, 0.3])
    np.testing.assert_allclose(ev.dbs_action(0.0, 0.0), [-1.0, -1.0])
    with pytest.raises(ValueError, match="dbs_action"):
        ev.dbs_action(1.5, 130.0)
    with pytest.raises(ValueError, match="actions"):
        ev.evaluate_constants(np.zeros(2), "nms_gym/DBS-v1")
