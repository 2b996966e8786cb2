"""agents/train.py and agents/evaluate.py: smoke training, bundle reload, configs, reproducibility."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

AGENTS = Path(__file__).resolve().parents[1] / "agents"
CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "agents"
sys.path.insert(0, str(AGENTS))

pytest.importorskip("stable_baselines3")

import _common  # noqa: E402
import evaluate as evaluate_script  # noqa: E402
import train as train_script  # noqa: E402

from nms_gym._config import ConfigError  # noqa: E402

SMOKE = ["total_timesteps=4096", "n_envs=4", "eval_freq=2048", "eval_episodes=2", "hyperparams.n_steps=512",
         "hyperparams.batch_size=256", "hyperparams.n_epochs=2"]  # fmt: skip


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo_smoke")
    result = train_script.train(str(CONFIGS / "ppo_hip_swing.toml"), str(out), SMOKE, progress_bar=False)
    return out, result


def test_smoke_training_writes_a_complete_bundle(ppo_run):
    out, result = ppo_run
    for name in ("config.json", "config_source.toml", "command.txt", "versions.json", "policy.pt",
                 "normalization.json", "model.zip", "evaluation.json", "learning_curve.png", "evaluations.npz",
                 "monitor.csv"):  # fmt: skip
        assert (out / name).exists(), name
    assert json.loads((out / "config.json").read_text())["total_timesteps"] == 4096
    v = json.loads((out / "versions.json").read_text())
    assert {"torch", "stable_baselines3", "gymnasium", "nms_gym"} <= set(v)
    for who in ("agent", "constant_baseline", "random_baseline"):
        m = result[who]["mean"]
        assert np.isfinite(m["return"]) and 0 <= m["period_error"] <= 1 and m["effort"] >= 0
    assert any((out / "tb").iterdir())  # TensorBoard logs


def test_bundle_reloads_and_reproduces_its_evaluation(ppo_run):
    out, result = ppo_run
    again = evaluate_script.evaluate(str(out))
    for who in ("agent", "constant_baseline", "random_baseline"):
        assert again[who]["episodes"] == result[who]["episodes"]


def test_same_seed_same_first_update(tmp_path):
    sets = [*SMOKE, "total_timesteps=2048", "eval_freq=0", "n_envs=4"]
    states = []
    for _ in range(2):
        cfg = _common.load_config(CONFIGS / "ppo_hip_swing.toml", sets)
        env = _common.make_train_env(cfg)
        model = _common.build_model(cfg, env)
        model.learn(cfg.total_timesteps)
        states.append(({n: p.detach().clone() for n, p in model.policy.state_dict().items()},
                       dict(model.logger.name_to_value)))  # fmt: skip
    (s0, log0), (s1, log1) = states
    for n in s0:
        assert (s0[n] == s1[n]).all(), n
    assert log0 == log1 and "train/policy_gradient_loss" in log0


def test_sac_config_trains_briefly(tmp_path):
    cfg = _common.load_config(CONFIGS / "sac_hip_swing.toml", ["total_timesteps=600", "hyperparams.learning_starts=200",
                                                               "n_envs=2"])  # fmt: skip
    env = _common.make_train_env(cfg)
    model = _common.build_model(cfg, env)
    model.learn(cfg.total_timesteps)
    assert model.num_timesteps >= 600


def test_config_errors_are_clear(tmp_path):
    base = (CONFIGS / "ppo_hip_swing.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(base + "\nlearning_rat = 1.0\n")
    with pytest.raises(ConfigError, match="learning_rat"):
        _common.load_config(bad)
    with pytest.raises(ConfigError, match="n_envs"):
        _common.load_config(CONFIGS / "ppo_hip_swing.toml", ["n_envs=0"])
    with pytest.raises(ConfigError, match=r"unknown PPO argument\(s\) \['learning_rat'\]"):
        _common.load_config(CONFIGS / "ppo_hip_swing.toml", ["hyperparams.learning_rat=1e-3"])
    with pytest.raises(ConfigError, match="expected key=value"):
        _common.load_config(CONFIGS / "ppo_hip_swing.toml", ["total_timesteps"])
    with pytest.raises(ConfigError, match="algo"):
        _common.load_config(CONFIGS / "ppo_hip_swing.toml", ['algo="DQN"'])
    with pytest.raises(ConfigError, match="total_timesteps"):
        _common.load_config(CONFIGS / "ppo_hip_swing.toml", ['total_timesteps="many"'])
    assert train_script.main([str(bad), "--out", str(tmp_path / "x")]) == 2
    with pytest.raises(FileNotFoundError, match="not a run bundle"):
        evaluate_script.evaluate(str(tmp_path))


def test_every_shipped_config_loads():
    for path in sorted(CONFIGS.glob("*.toml")):
        cfg = _common.load_config(path)
        assert cfg.algo in ("PPO", "SAC")
