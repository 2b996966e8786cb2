"""agents/train.py and agents/evaluate.py: smoke training, bundle reload, configs, reproducibility."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

AGENTS = Path(__file__).resolve().parents[1] / "agents"
CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "agents"
sys.path.insert(0, str(AGENTS))

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

import _common  # noqa: E402
import evaluate as evaluate_script  # noqa: E402
import train as train_script  # noqa: E402

import nms_gym  # noqa: E402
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
    with pytest.raises(ConfigError, match=r"TrainConfig.n_envs: must be <= 1024, got 100000"):
        _common.load_config(CONFIGS / "ppo_hip_swing.toml", ["n_envs=100000"])  # (it sat in its first rollout)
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


# ------------------------------------------------------------------------------------------------ bundle safety
# All of these tamper with copies of the one smoke bundle (ppo_run) or train TINY runs (64 steps, 1 env).

TINY = ["total_timesteps=64", "n_envs=1", "eval_freq=0", "eval_episodes=1", "checkpoint_freq=0",
        "hyperparams.n_steps=64", "hyperparams.batch_size=64", "hyperparams.n_epochs=1"]  # fmt: skip
PPO_TOML = str(CONFIGS / "ppo_hip_swing.toml")
VALID_IDS = "'nms_gym/HipSwing-v0'"  # every valid-ids list in a message names it


def _copy(ppo_run, tmp_path, name="bundle") -> Path:
    dst = tmp_path / name
    shutil.copytree(ppo_run[0], dst)
    return dst


def _edit_json(path: Path, **changes) -> None:
    data = json.loads(path.read_text())
    data.update(changes)
    path.write_text(json.dumps(data))


def _snapshot(folder: Path) -> dict[str, str]:
    """relative path -> sha256 of every file under ``folder``."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}  # fmt: skip


def _siblings(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.parent.iterdir() if p.name != folder.name and p.name.startswith(folder.name))


def test_module_part_in_env_id_is_refused_before_any_import(ppo_run, tmp_path, monkeypatch, capsys):
    run = _copy(ppo_run, tmp_path)
    marker = tmp_path / "MARKER"
    (run / "payload.py").write_text(f"open({str(marker)!r}, 'w').write('pwned')\n")
    monkeypatch.syspath_prepend(str(run))  # as when a bundle lies under the project root: the payload is importable
    monkeypatch.delitem(sys.modules, "payload", raising=False)
    assert importlib.util.find_spec("payload") is not None  # the check below is what protects, not luck
    _edit_json(run / "config.json", env_id="payload:nms_gym/HipSwing-v0")
    before = _snapshot(run)
    with pytest.raises(ConfigError, match=r"env_id: 'payload:nms_gym/HipSwing-v0' has a module part .*" + VALID_IDS):
        evaluate_script.evaluate(str(run))
    assert evaluate_script.main([str(run)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("evaluate.py: error: config.json: TrainConfig.env_id:") and err.count("\n") == 1
    assert not marker.exists() and "payload" not in sys.modules
    assert _snapshot(run) == before  # evaluation.json not overwritten
    with pytest.raises(ConfigError, match="module part"):  # the same check guards train.py (and any loader)
        _common.load_config(PPO_TOML, ['env_id="payload:nms_gym/HipSwing-v0"'])
    assert not marker.exists()


@pytest.mark.parametrize("env_id", ["CartPole-v1", "nms_gym/HipSwing-v9", "nms_gym/HipSwing", ""])
def test_unknown_env_id_is_refused(ppo_run, tmp_path, env_id):
    run = _copy(ppo_run, tmp_path)
    _edit_json(run / "config.json", env_id=env_id)
    with pytest.raises(ConfigError, match=rf"config.json: TrainConfig.env_id: unknown id '{env_id}'; valid ids: .*"
                                          + VALID_IDS):  # fmt: skip
        evaluate_script.evaluate(str(run))


def test_ids_registered_under_the_package_namespace_are_valid(monkeypatch):
    from gymnasium.envs.registration import EnvSpec, registry

    assert set(nms_gym.ENV_VARIANTS) <= set(_common.registered_env_ids())
    monkeypatch.setitem(registry, "nms_gym/Extra-v0", EnvSpec("nms_gym/Extra-v0", entry_point="nms_gym.envs:X"))
    monkeypatch.setitem(registry, "other/Extra-v0", EnvSpec("other/Extra-v0", entry_point="nms_gym.envs:X"))
    assert _common.load_config(PPO_TOML, ['env_id="nms_gym/Extra-v0"']).env_id == "nms_gym/Extra-v0"
    with pytest.raises(ConfigError, match="unknown id 'other/Extra-v0'"):
        _common.load_config(PPO_TOML, ['env_id="other/Extra-v0"'])


def test_missing_normalization_is_an_error(ppo_run, tmp_path):
    run = _copy(ppo_run, tmp_path)
    (run / "normalization.json").unlink()
    before = _snapshot(run)
    with pytest.raises(FileNotFoundError, match=r"normalization.json: missing, but config.json says normalize_obs = "
                                                "true"):  # fmt: skip
        evaluate_script.evaluate(str(run))
    assert _snapshot(run) == before


def test_stray_normalization_is_an_error(ppo_run, tmp_path):
    """normalize_obs = false with a normalization.json: ambiguous (which did the policy see?), so refused."""
    run = _copy(ppo_run, tmp_path)
    _edit_json(run / "config.json", normalize_obs=False)
    with pytest.raises(_common.BundleError, match=r"normalization.json: present, but config.json says normalize_obs "
                                                  "= false"):  # fmt: skip
        evaluate_script.evaluate(str(run))


NORMALIZATION_ERRORS = {
    "mean too short": ({"mean": [0.0] * 27, "var": [1.0] * 27},
                       r"normalization.json.mean: 27 values, but the env's observations have shape \(28,\)"),
    "mean not finite": ({"mean": [0.0] * 27 + [float("nan")]}, r"normalization.json.mean\[27\]: expected a finite"),
    "mean not numbers": ({"mean": ["a"] * 28}, r"normalization.json.mean\[0\]: expected a number, got 'a'"),
    "mean not a list": ({"mean": 0.0}, r"normalization.json.mean: expected an array"),
    "var length": ({"var": [1.0] * 29}, r"normalization.json: var: 29 values but mean has 28"),
    "var negative": ({"var": [1.0] * 5 + [-0.5] + [1.0] * 22}, r"normalization.json: var\[5\]: must be >= 0, got -0.5"),
    "var infinite": ({"var": [float("inf")] * 28}, r"normalization.json.var\[0\]: expected a finite number, got inf"),
    "count zero": ({"count": 0}, r"normalization.json: count: must be > 0, got 0"),
    "count bool": ({"count": True}, r"normalization.json.count: expected a number, got True"),
    "clip_obs negative": ({"clip_obs": -10.0}, r"normalization.json: clip_obs: must be > 0, got -10.0"),
    "epsilon zero": ({"epsilon": 0.0}, r"normalization.json: epsilon: must be > 0, got 0.0"),
    "unknown key": ({"clip_reward": 10.0}, r"normalization.json: unknown key\(s\) \['clip_reward'\]"),
    "missing key": ({"epsilon": None}, r"normalization.json: missing key 'epsilon'"),
    "not JSON": (None, r"normalization.json: invalid JSON"),
    "not an object": ([], r"normalization.json: expected a table"),
}  # fmt: skip


@pytest.mark.parametrize("case", NORMALIZATION_ERRORS, ids=list(NORMALIZATION_ERRORS))
def test_normalization_schema_errors_name_the_field(ppo_run, tmp_path, case):
    run = _copy(ppo_run, tmp_path)
    change, message = NORMALIZATION_ERRORS[case]
    path = run / "normalization.json"
    if change is None:
        path.write_text("{mean: [")
    elif isinstance(change, list):
        path.write_text("[]")
    else:
        data = json.loads(path.read_text())
        data.update(change)
        path.write_text(json.dumps({k: v for k, v in data.items() if v is not None}))
    before = _snapshot(run)
    with pytest.raises(_common.BundleError, match=message) as info:
        evaluate_script.evaluate(str(run))
    assert "\n" not in str(info.value)
    assert _snapshot(run) == before


def _policy_state(run: Path) -> dict:
    return torch.load(run / "policy.pt", weights_only=True)


POLICY_ERRORS = {
    "pickled object": (lambda s: {"x": Path("/")}, r"policy.pt: not a weights-only state dict \(Unsupported global"),
    "not a state dict": (lambda s: list(s.values()), r"policy.pt: expected a state dict .* got list"),
    "missing key": (lambda s: {k: v for k, v in s.items() if k != "log_std"},
                    r"policy.pt: does not match config.json's network .* missing keys \['log_std'\]"),
    "extra key": (lambda s: {**s, "extra.weight": torch.zeros(1)}, r"unexpected keys \['extra.weight'\]"),
    "wrong shape": (lambda s: {**s, "mlp_extractor.policy_net.0.weight": torch.zeros(32, 28)},
                    r"'mlp_extractor.policy_net.0.weight' has shape \[32, 28\], but .* \[64, 64\]\) needs \[64, 28\]"),
    "garbage": (None, r"policy.pt: not a weights-only state dict"),
    "NaN weights": (lambda s: {**s, "log_std": torch.full_like(s["log_std"], float("nan"))},
                    r"policy.pt: 'log_std' holds \d+ non-finite value\(s\) \(NaN or inf\): a corrupt or diverged"),
}  # fmt: skip


@pytest.mark.parametrize("case", POLICY_ERRORS, ids=list(POLICY_ERRORS))
def test_policy_that_does_not_fit_the_config_is_refused(ppo_run, tmp_path, case):
    run = _copy(ppo_run, tmp_path)
    make, message = POLICY_ERRORS[case]
    if make is None:
        (run / "policy.pt").write_bytes(b"not a torch file")
    else:
        torch.save(make(_policy_state(run)), run / "policy.pt")
    before = _snapshot(run)
    with pytest.raises(_common.BundleError, match=message) as info:
        evaluate_script.evaluate(str(run))
    assert "\n" not in str(info.value)
    assert _snapshot(run) == before


def test_changed_network_in_config_is_refused(ppo_run, tmp_path):
    run = _copy(ppo_run, tmp_path)
    _edit_json(run / "config.json", policy={"net_arch": [32], "activation": "tanh", "log_std_init": -1.0})
    with pytest.raises(_common.BundleError, match=r"policy.pt: does not match config.json's network \(PPO, net_arch "
                                                  r"\[32\]\)"):  # fmt: skip
        evaluate_script.evaluate(str(run))


EVALUATE_MAIN_ERRORS = {
    "not a bundle": (lambda run: (run / "policy.pt").unlink(), "not a run bundle (expected config.json and policy.pt)"),
    "config.json not JSON": (lambda run: (run / "config.json").write_text("{"), "config.json: invalid JSON"),
    "unknown config key": (lambda run: _edit_json(run / "config.json", learning_rat=1),
                           "config.json: unknown key(s) ['learning_rat']"),
    "bad env_kwargs": (lambda run: _edit_json(run / "config.json", env_kwargs={"foo": 1}),
                       "config.json: env 'nms_gym/HipSwing-v1' cannot be built from env_kwargs {'foo': 1}"),
    "stats": (lambda run: _edit_json(run / "normalization.json", count=-1), "normalization.json: count: must be > 0"),
    "policy": (lambda run: torch.save({}, run / "policy.pt"), "policy.pt: does not match"),
    "episodes": (None, "--episodes: must be >= 1, got 0"),
}  # fmt: skip


@pytest.mark.parametrize("case", EVALUATE_MAIN_ERRORS, ids=list(EVALUATE_MAIN_ERRORS))
def test_evaluate_main_prints_one_clean_line_and_exits_2(ppo_run, tmp_path, capsys, case):
    run = _copy(ppo_run, tmp_path)
    tamper, message = EVALUATE_MAIN_ERRORS[case]
    if tamper is not None:
        tamper(run)
    before = _snapshot(run)
    assert evaluate_script.main([str(run), *(["--episodes", "0"] if tamper is None else [])]) == 2
    out, err = capsys.readouterr()
    assert message in err and err.startswith("evaluate.py: error: ") and err.count("\n") == 1 and out == ""
    assert _snapshot(run) == before


def test_genuine_bugs_still_raise(ppo_run, tmp_path, monkeypatch):
    run = _copy(ppo_run, tmp_path)
    monkeypatch.setattr(evaluate_script, "evaluate_bundle", lambda *a, **k: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        evaluate_script.main([str(run)])


def test_evaluation_json_is_replaced_atomically(ppo_run, tmp_path, monkeypatch):
    run = _copy(ppo_run, tmp_path)
    before = (run / "evaluation.json").read_bytes()
    monkeypatch.setattr(json, "dumps", lambda *a, **k: 1 / 0)  # fails while serialising the new evaluation.json
    with pytest.raises(ZeroDivisionError):
        _common.write_json_atomic(run / "evaluation.json", {"x": 1})
    monkeypatch.undo()
    assert (run / "evaluation.json").read_bytes() == before and sorted(p.name for p in run.glob(".*")) == []
    _common.write_json_atomic(run / "evaluation.json", {"x": 1})
    assert json.loads((run / "evaluation.json").read_text()) == {"x": 1}


# ------------------------------------------------------------------------------------------------ train.py --out


@pytest.mark.parametrize("flags", [[], ["--set", "seed=1"]])
def test_nonempty_out_is_refused_without_force(ppo_run, tmp_path, capsys, flags):
    run = _copy(ppo_run, tmp_path)
    before = _snapshot(run)
    assert train_script.main([PPO_TOML, "--out", str(run), *flags]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"train.py: error: --out {run}: not empty (a previous run?); pass --force to replace it")
    assert err.endswith("or --resume to continue training it\n") and err.count("\n") == 1
    assert _snapshot(run) == before and _siblings(run) == []


def test_force_refuses_a_folder_that_is_not_a_bundle(tmp_path):
    other = tmp_path / "notes"
    other.mkdir()
    (other / "thesis.tex").write_text("precious")
    with pytest.raises(_common.BundleError, match=r"--force: .*notes is not a run bundle \(no config.json\)"):
        train_script.train(PPO_TOML, str(other), TINY, progress_bar=False, force=True)
    assert (other / "thesis.tex").read_text() == "precious"


def test_force_replaces_the_old_bundle(ppo_run, tmp_path):
    run = _copy(ppo_run, tmp_path)
    (run / "stale.txt").write_text("from the old run")
    train_script.train(PPO_TOML, str(run), TINY, progress_bar=False, force=True)
    assert not (run / "stale.txt").exists() and not (run / "tb" / "PPO_2").exists()
    assert json.loads((run / "config.json").read_text())["total_timesteps"] == 64
    assert json.loads((run / "training.json").read_text())["timesteps"] == 64
    assert _siblings(run) == []  # neither the temporary folder nor the old one is left
    assert oct(run.stat().st_mode & 0o777) == oct(0o777 & ~_umask())  # as a mkdir would make it, not mkdtemp's 700
    assert evaluate_script.evaluate(str(run))["episodes"] == 1


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_resume_continues_from_the_saved_weights(ppo_run, tmp_path, monkeypatch):
    import stable_baselines3

    run = _copy(ppo_run, tmp_path)
    old_policy = _policy_state(run)
    old_norm = json.loads((run / "normalization.json").read_text())
    old_evals = np.load(run / "evaluations.npz")["timesteps"].tolist()
    old_monitor = (run / "monitor.csv").read_text().splitlines()
    seen = {}
    learn = stable_baselines3.PPO.learn

    def spy(self, total_timesteps, **kw):
        seen["state"] = {k: v.detach().clone() for k, v in self.policy.state_dict().items()}
        seen["optimizer_state"] = len(self.policy.optimizer.state_dict()["state"])
        seen["num_timesteps"], seen["asked"] = self.num_timesteps, total_timesteps
        seen["obs_count"] = float(self.env.obs_rms.count)
        return learn(self, total_timesteps, **kw)

    monkeypatch.setattr(stable_baselines3.PPO, "learn", spy)
    train_script.train(PPO_TOML, str(run), [*SMOKE, "total_timesteps=8192"], progress_bar=False, resume=True)
    assert seen["num_timesteps"] == 4096 and seen["asked"] == 4096  # the remaining steps, on top of the saved ones
    assert set(seen["state"]) == set(old_policy)
    for name, value in old_policy.items():
        assert torch.equal(seen["state"][name], value), name  # started from the saved weights ...
    assert seen["optimizer_state"] > 0  # ... and the saved Adam state (a fresh optimiser has none)
    assert seen["obs_count"] == old_norm["count"]  # ... and the saved observation statistics
    training = json.loads((run / "training.json").read_text())
    assert training["timesteps"] == 8192 and training["resumed_from"] == [4096]
    assert json.loads((run / "config.json").read_text())["total_timesteps"] == 8192
    assert json.loads((run / "normalization.json").read_text())["count"] > old_norm["count"]
    assert not all(torch.equal(v, _policy_state(run)[k]) for k, v in old_policy.items())  # it trained
    assert np.load(run / "evaluations.npz")["timesteps"].tolist() == [*old_evals, 6144, 8192]
    monitor = (run / "monitor.csv").read_text().splitlines()
    assert monitor[: len(old_monitor)] == old_monitor and len(monitor) == len(old_monitor) + 4  # 4 more episodes
    times = [float(line.split(",")[2]) for line in monitor[2:]]
    assert times == sorted(times)  # the new rows' times are shifted onto the old file's start
    assert len((run / "command.txt").read_text().splitlines()) == 2 and _siblings(run) == []


RESUME_ERRORS = {
    "other config": (["seed=1"], ConfigError, r"--resume: the config differs from .*config.json in \['seed'\] \(only"),
    "no more steps": ([], ConfigError, r"--resume: total_timesteps = 4096, but the run in .* has 4096 steps already"),
    "no model.zip": (["total_timesteps=6144", "rm model.zip"], FileNotFoundError, r"model.zip: missing"),
    "bad evaluations": (["total_timesteps=6144", "garble evaluations.npz"], _common.BundleError,
                        r"evaluations.npz: unreadable"),
    "bad monitor": (["total_timesteps=6144", "garble monitor.csv"], _common.BundleError, r"monitor.csv: expected"),
    "bad model.zip": (["total_timesteps=6144", "garble model.zip"], _common.BundleError,
                      r"model.zip: not an SB3 model archive"),
    "other network in model.zip": (["total_timesteps=6144", "swap model.zip"], _common.BundleError,
                                   r"model.zip: does not match config.json's network"),
}  # fmt: skip


@pytest.mark.parametrize("case", RESUME_ERRORS, ids=list(RESUME_ERRORS))
def test_resume_refuses_what_it_cannot_continue(ppo_run, tmp_path, case):
    run = _copy(ppo_run, tmp_path)
    sets, error, message = RESUME_ERRORS[case]
    for s in sets:
        if s.startswith("rm "):
            (run / s[3:]).unlink()
        elif s.startswith("garble "):
            (run / s[7:]).write_text("garbage")
        elif s == "swap model.zip":  # a model.zip whose policy has other layer sizes
            cfg = _common.load_config(PPO_TOML, [*SMOKE, "policy.net_arch=[16]"])
            env = _common.make_train_env(cfg, n_envs=1)
            model = _common.build_model(cfg, env)
            model.num_timesteps = 4096  # consistent with training.json: only the network differs
            model.save(run / "model.zip")
            env.close()
    before = _snapshot(run)
    with pytest.raises(error, match=message):
        train_script.train(PPO_TOML, str(run), [*SMOKE, *(s for s in sets if "=" in s)], progress_bar=False,
                           resume=True)  # fmt: skip
    assert _snapshot(run) == before and _siblings(run) == []


def _fail_in_learn(monkeypatch):
    import stable_baselines3
    from stable_baselines3.common.callbacks import BaseCallback

    learn = stable_baselines3.PPO.learn

    class CtrlC(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= 32:  # half-way through the TINY run: the temporary bundle is half-written
                raise KeyboardInterrupt("injected Ctrl-C mid-training")
            return True

    def interrupted(self, total_timesteps, callback=None, **kwargs):
        return learn(self, total_timesteps, callback=[callback, CtrlC()], **kwargs)

    monkeypatch.setattr(stable_baselines3.PPO, "learn", interrupted)
    return KeyboardInterrupt, "injected Ctrl-C mid-training"


def _fail_in_evaluation(monkeypatch):
    def evaluate_bundle(*args, **kwargs):
        raise RuntimeError("injected failure in the final evaluation")

    monkeypatch.setattr(train_script, "evaluate_bundle", evaluate_bundle)
    return RuntimeError, "injected failure in the final evaluation"


@pytest.mark.parametrize("over_old", [False, True], ids=["fresh", "force-over-old"])
@pytest.mark.parametrize("fail", [_fail_in_learn, _fail_in_evaluation], ids=["in-training", "in-evaluation"])
def test_a_failure_leaves_no_half_bundle(ppo_run, tmp_path, monkeypatch, fail, over_old):
    run = _copy(ppo_run, tmp_path) if over_old else tmp_path / "runs" / "new"
    before = _snapshot(run) if over_old else None
    error, message = fail(monkeypatch)
    with pytest.raises(error, match=message):
        train_script.train(PPO_TOML, str(run), TINY, progress_bar=False, force=over_old)
    if over_old:
        assert _snapshot(run) == before  # the old bundle, untouched
    else:
        assert not run.exists()
    assert _siblings(run) == []  # and no temporary folder


def test_config_errors_make_no_folder(tmp_path, capsys):
    out = tmp_path / "runs" / "x"
    assert train_script.main([PPO_TOML, "--out", str(out), "--set", 'env_kwargs.impairments="nope"']) == 2
    err = capsys.readouterr().err
    expected = "ppo_hip_swing.toml: env 'nms_gym/HipSwing-v1' cannot be built from env_kwargs {'impairments': 'nope'}"
    assert err.startswith(f"train.py: error: {expected}: unknown profile 'nope'") and err.count("\n") == 1
    assert not (tmp_path / "runs").exists()


TRAIN_MAIN_ERRORS = {
    "module env_id": (['env_id="payload:x"'], "ppo_hip_swing.toml: TrainConfig.env_id: 'payload:x' has a module part"),
    "unknown key": (["learning_rat=1"], "ppo_hip_swing.toml: unknown key(s) ['learning_rat']"),
    "bad hyperparameter value": (["hyperparams.learning_rate=\"fast\""],
                                 "ppo_hip_swing.toml: the PPO model cannot be built from policy/hyperparams"),
}  # fmt: skip


@pytest.mark.parametrize("case", TRAIN_MAIN_ERRORS, ids=list(TRAIN_MAIN_ERRORS))
def test_train_main_prints_one_clean_line_and_exits_2(tmp_path, capsys, case):
    sets, message = TRAIN_MAIN_ERRORS[case]
    argv = [PPO_TOML, "--out", str(tmp_path / "x")]
    for s in sets:
        argv += ["--set", s]
    assert train_script.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"train.py: error: {message}") and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "x").exists()
