"""nms_gym with the RL ecosystem: the ids in processes that never imported nms_gym, every code block of
docs/ecosystem.md (run as a script in a fresh interpreter), TorchRL, and the RLlib trainer's strict config.

Blocks and tests that need an optional package (torchrl, rl_zoo3, moviepy, ray) are skipped where it is not
installed: ``pip install -e '.[ecosystem]'`` runs all but Ray's (tests/test_rllib.py and docs/rllib.md for Ray).
"""

from __future__ import annotations

import functools
import importlib.util
import os
import re
import shlex
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import nms_gym

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "ecosystem.md"
IDS = list(nms_gym.ENV_VARIANTS)


def _env() -> dict[str, str]:
    """The environment of a child interpreter: nms_gym importable (installed or from this checkout), one thread."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


# ---------------------------------------------------------------------------------------------------------------
# Ids in every process
def test_every_prefixed_id_works_in_a_fresh_interpreter():
    code = textwrap.dedent(f"""
        import importlib
        import sys
        import gymnasium as gym
        assert "nms_gym" not in sys.modules
        for env_id in {IDS!r}:
            env = gym.make("nms_gym:" + env_id)
            assert env.spec.id == env_id and env.spec.max_episode_steps == 1000, env.spec
            env.reset(seed=0)
            env.step(env.action_space.sample())
            venv = gym.make_vec("nms_gym:" + env_id, num_envs=2, vectorization_mode="vector_entry_point")
            module, name = gym.spec(env_id).vector_entry_point.split(":")  # the id's own native vector class
            assert type(venv) is getattr(importlib.import_module(module), name), type(venv)
            venv.reset(seed=0)
            venv.step(venv.action_space.sample())
        print("ok", len({IDS!r}))
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_env(), timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split() == ["ok", str(len(IDS))]


def test_prefixed_id_in_spawned_workers_equals_the_in_process_env():
    """``AsyncVectorEnv(context="spawn")`` of ``gym.make("nms_gym:<id>")``: the workers, which import nothing of this
    process, make the same envs (a stochastic PD id, bit for bit against a ``SyncVectorEnv`` here)."""
    env_id = "nms_gym:nms_gym/HipSwing-PD-tremor-v0"
    fns = [functools.partial(gym.make, env_id, max_episode_steps=15) for _ in range(2)]
    spawned = gym.vector.AsyncVectorEnv(fns, context="spawn")
    local = gym.vector.SyncVectorEnv(fns)
    try:
        np.testing.assert_array_equal(spawned.reset(seed=4)[0], local.reset(seed=4)[0])
        rng = np.random.default_rng(0)
        for k in range(20):  # across an autoreset
            a = rng.uniform(-1, 1, (2, 4)).astype(np.float32)
            for x, y in zip(spawned.step(a)[:4], local.step(a)[:4], strict=True):
                np.testing.assert_array_equal(x, y, err_msg=f"step {k}")
    finally:
        spawned.close()
        local.close()


# ---------------------------------------------------------------------------------------------------------------
# docs/ecosystem.md: every fenced block runs
_BLOCK = re.compile(r"^```(\w+) test=([\w-]+)([^\n]*)\n(.*?)^```", re.S | re.M)


def _blocks() -> list[tuple[str, str, list[str], str]]:
    """(name, language, required modules, code) of each block of docs/ecosystem.md."""
    text = DOC.read_text()
    blocks = []
    for lang, name, rest, code in _BLOCK.findall(text):
        req = re.search(r"requires=([\w.,]+)", rest)
        blocks.append((name, lang, req.group(1).split(",") if req else [], code))
    return blocks


BLOCKS = _blocks()


def test_every_block_of_the_doc_is_marked_for_testing():
    fences = re.findall(r"^```(\w+)", DOC.read_text(), re.M)
    assert len(fences) == len(BLOCKS), "a fenced code block of docs/ecosystem.md without 'test=NAME'"
    names = [b[0] for b in BLOCKS]
    assert len(set(names)) == len(names), names
    for name in ("ids", "cleanrl", "vector-wrappers", "sb3-subproc", "sb3-native", "rl-zoo3", "torchrl", "rllib"):
        assert name in names, name


def _missing(modules: list[str]) -> str | None:
    for m in modules:
        try:
            if importlib.util.find_spec(m) is None:
                return m
        except ModuleNotFoundError:
            return m
    return None


@pytest.mark.parametrize("name,lang,requires,code", BLOCKS, ids=[b[0] for b in BLOCKS])
def test_doc_block_runs(name, lang, requires, code, tmp_path):
    """Each block as a user runs it: a script (or shell lines) in a fresh interpreter, from the repository root
    (the blocks name configs/ paths), writing into a temporary directory."""
    missing = _missing(requires)
    if missing:
        pytest.skip(f"needs {missing} (not installed here)")
    env = _env()
    if lang == "python":
        script = tmp_path / f"snippet_{name.replace('-', '_')}.py"  # (not a package's name: it would shadow it)
        script.write_text(code)
        commands = [[sys.executable, str(script)]]
    else:
        assert lang == "bash", lang
        lines = [ln for ln in code.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
        commands = []
        for ln in lines:
            argv = shlex.split(ln)
            assert argv[0] == "python", ln
            argv = [sys.executable, *argv[1:]]
            commands.append([str(ROOT / a) if a.startswith("configs/") else a for a in argv])
    for argv in commands:
        out = subprocess.run(argv, capture_output=True, text=True, env=env, cwd=tmp_path, timeout=400)
        assert out.returncode == 0, f"{name}: {shlex.join(argv)}\n{out.stdout[-2000:]}\n{out.stderr[-4000:]}"
    if name == "cleanrl":
        lengths = re.findall(r"length (\d+)", out.stdout)
        assert lengths == ["1000"] * 4, out.stdout
    if name == "rllib":
        assert "episode length: 1000.0" in out.stdout, out.stdout
    if name == "record-video":
        assert list((tmp_path / "videos").glob("*.mp4"))
    if name == "rl-zoo3":
        assert list((tmp_path / "logs" / "ppo" / "nms_gym-HipSwing-v1_1").glob("*.zip"))
        assert list((tmp_path / "videos").glob("*.mp4"))


# ---------------------------------------------------------------------------------------------------------------
# TorchRL
def test_torchrl_wraps_the_native_env_and_replays_the_single_env():
    """``GymWrapper`` over the native env passes ``check_env_specs`` in both autoreset modes TorchRL takes; with
    ``Disabled`` (TorchRL's preference) a rollout across resets is the single env's, step for step."""
    pytest.importorskip("torchrl")
    from torchrl.envs import GymWrapper
    from torchrl.envs.utils import check_env_specs

    limit, n = 20, 3
    envs = {}
    for mode in ("SameStep", "Disabled"):
        venv = gym.make_vec("nms_gym/HipSwing-v1", num_envs=n, vectorization_mode="vector_entry_point",
                            max_episode_steps=limit, autoreset_mode=mode)  # fmt: skip
        envs[mode] = env = GymWrapper(venv)
        assert tuple(env.batch_size) == (n,)
        check_env_specs(env, seed=0)
    # SAME_STEP: episodes of `limit` steps (TorchRL resets again when every sub-env ends at once: no replay here)
    td = envs["SameStep"].rollout(2 * limit + 5, break_when_any_done=False)
    done = td["next", "done"][..., 0]
    assert done.sum().item() == 2 * n and done[:, limit - 1].all() and done[:, 2 * limit - 1].all()
    # DISABLED (TorchRL resets the ended sub-envs through reset_mask): the single env's episodes, step for step
    env = envs["Disabled"]
    env.set_seed(5)  # sub-env i: seed 5 + i; rollout() resets again, so its first episode is each seed's second
    td = env.rollout(2 * limit + 5, break_when_any_done=False)
    for i in range(n):
        single = gym.make("nms_gym/HipSwing-v1", max_episode_steps=limit)
        single.reset(seed=5 + i)
        obs, _ = single.reset()
        for k in range(2 * limit + 5):
            if k and k % limit == 0:
                obs, _ = single.reset()
            np.testing.assert_array_equal(obs, td["observation"][i, k].numpy(), err_msg=f"sub-env {i} step {k}")
            obs, r, te, tr, _ = single.step(td["action"][i, k].numpy())
            assert np.float32(r) == td["next", "reward"][i, k, 0].item(), (i, k)
            assert (te, tr) == (td["next", "terminated"][i, k, 0].item(), td["next", "truncated"][i, k, 0].item())
        np.testing.assert_array_equal(obs, td["next", "observation"][i, -1].numpy())


# ---------------------------------------------------------------------------------------------------------------
# agents/train_rllib.py: the config is strict without Ray
def _rllib_trainer():
    sys.path.insert(0, str(ROOT / "agents"))
    try:
        import train_rllib
    finally:
        sys.path.remove(str(ROOT / "agents"))
    return train_rllib


def test_rllib_config_is_strict():
    from nms_gym._config import ConfigError

    tr = _rllib_trainer()
    config = ROOT / "configs" / "rllib" / "ppo_hip_swing.toml"
    cfg = tr.load_config(config)
    assert cfg.env_id == "nms_gym/HipSwing-v1" and cfg.env_runners.num_envs_per_env_runner == 8
    cfg = tr.load_config(config, ["env_runners.num_env_runners=4", 'env_id="nms_gym/HipSwing-PD-mild-v0"'])
    assert cfg.env_runners.num_env_runners == 4 and tr.qualified_id(cfg.env_id) == "nms_gym:nms_gym/HipSwing-PD-mild-v0"
    bad = {
        "ppo.learning_rate=1e-4": "unknown key",
        "env_runners.num_env_runners=-1": "must be >= 0",
        'env_kwargs.autoreset_mode="SameStep"': "NEXT_STEP",
        "env_kwargs.num_envs=4": "set by RLlib",
        'env_id="nms_gym/Nope-v0"': "env_id",
        'env_id="CartPole-v1"': "nms_gym id",
        "ppo.minibatch_size=8192": "exceeds",
    }
    for override, message in bad.items():
        with pytest.raises(ConfigError, match=message):
            tr.load_config(config, [override])


def test_the_walking_rllib_config_builds_its_env():
    """configs/rllib/ppo_walk.toml parses strictly and its env kwargs make the native walking vector env."""
    import gymnasium as gym

    tr = _rllib_trainer()
    cfg = tr.load_config(ROOT / "configs" / "rllib" / "ppo_walk.toml")
    assert cfg.env_id == "nms_gym/Walk-v0" and cfg.env_kwargs == {"aid": 0.6, "command_mode": "shared"}
    venv = gym.make_vec(tr.qualified_id(cfg.env_id), num_envs=2, vectorization_mode="vector_entry_point",
                        **cfg.env_kwargs)  # fmt: skip
    _, info = venv.reset(seed=0)
    np.testing.assert_array_equal(info["aid_level"], [0.6, 0.6])


def test_rl_zoo3_hyperparameters_name_every_registered_id():
    """``configs/rl_zoo3/ppo.yml`` has an entry for each id (rl_zoo3 refuses an env without hyperparameters)."""
    import re

    import nms_gym

    text = (ROOT / "configs" / "rl_zoo3" / "ppo.yml").read_text()
    keys = set(re.findall(r"^(nms_gym/[\w-]+):", text, flags=re.M))
    assert keys == set(nms_gym.ENV_VARIANTS)
