"""Train an SB3 agent as a surrogate basal ganglia on an nms_gym env, and write a reproducible run bundle.

    python agents/train.py configs/agents/ppo_hip_swing.toml --out runs/ppo0 [--set key=value ...]

``--set`` overrides any config field (dotted keys, TOML literals): ``--set total_timesteps=4096``,
``--set hyperparams.learning_rate=1e-4``, ``--set env_id=\"nms_gym/HipSwing-PD-moderate-v0\"``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from _common import (
    build_model,
    config_to_json,
    evaluate_bundle,
    load_config,
    make_train_env,
    save_normalization,
    summary_table,
    versions,
)


def learning_curve(run_dir: Path) -> None:
    """learning_curve.png: monitor episode returns and periodic evaluation returns vs environment steps."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover
        return
    fig, ax = plt.subplots(figsize=(6, 3.5))
    mon = run_dir / "monitor.csv"
    if mon.exists():
        rows = np.genfromtxt(mon, delimiter=",", skip_header=2)
        if rows.ndim == 2 and len(rows):
            steps = np.cumsum(rows[:, 1])
            ax.plot(steps, rows[:, 0], ".", ms=3, alpha=0.4, color="tab:grey", label="training episodes")
    ev = run_dir / "evaluations.npz"
    if ev.exists():
        d = np.load(ev)
        m, s = d["results"].mean(1), d["results"].std(1)
        ax.errorbar(d["timesteps"], m, yerr=s, color="tab:red", marker="o", ms=3, capsize=2, label="evaluation")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return")
    ax.legend(frameon=False, fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(run_dir / "learning_curve.png", dpi=110)
    plt.close(fig)


def train(config: str, out: str, overrides: list[str], progress_bar: bool = True) -> dict:
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback
    from stable_baselines3.common.vec_env import VecNormalize

    cfg = load_config(config, overrides)
    run = Path(out)
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.json").write_text(json.dumps(config_to_json(cfg), indent=2))
    shutil.copyfile(config, run / "config_source.toml")
    (run / "command.txt").write_text(shlex.join([sys.executable, *sys.argv]) + "\n")
    (run / "versions.json").write_text(json.dumps(versions(), indent=2))

    env = make_train_env(cfg, monitor_file=run / "monitor.csv")
    gamma = cfg.hyperparams.get("gamma", 0.99)
    env = VecNormalize(env, norm_obs=cfg.normalize_obs, norm_reward=cfg.normalize_reward, gamma=gamma)
    callbacks = []
    if cfg.eval_freq > 0:
        eval_env = VecNormalize(make_train_env(cfg, n_envs=1, seed=cfg.seed + 1_000_000), training=False,
                                norm_obs=cfg.normalize_obs, norm_reward=False)  # fmt: skip
        every = max(cfg.eval_freq // cfg.n_envs, 1)
        callbacks.append(EvalCallback(eval_env, n_eval_episodes=cfg.eval_episodes, eval_freq=every, log_path=str(run),
                                      deterministic=True, verbose=0))  # fmt: skip
    if cfg.checkpoint_freq > 0:
        callbacks.append(CheckpointCallback(max(cfg.checkpoint_freq // cfg.n_envs, 1), str(run / "checkpoints"),
                                            save_vecnormalize=True))  # fmt: skip
    model = build_model(cfg, env, tensorboard_log=str(run / "tb"))
    t0 = time.perf_counter()
    model.learn(cfg.total_timesteps, callback=CallbackList(callbacks), progress_bar=progress_bar)
    wall = time.perf_counter() - t0

    import torch

    torch.save(model.policy.state_dict(), run / "policy.pt")
    model.save(run / "model.zip")
    if cfg.normalize_obs:
        save_normalization(env, run / "normalization.json")
    (run / "training.json").write_text(json.dumps({"wall_s": wall, "timesteps": int(model.num_timesteps)}, indent=2))

    from _common import load_policy

    cfg2, policy = load_policy(run)  # evaluate exactly what evaluate.py will load
    result = evaluate_bundle(cfg2, policy, cfg.eval_episodes)
    result["training_wall_s"] = wall
    (run / "evaluation.json").write_text(json.dumps(result, indent=2))
    learning_curve(run)
    print(f"trained {cfg.algo} on {cfg.env_id} for {model.num_timesteps} steps in {wall:.0f} s -> {run}")
    print(summary_table(result))
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", help="configs/agents/*.toml")
    p.add_argument("--out", required=True, help="run directory (the bundle)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config field")
    p.add_argument("--no-progress-bar", action="store_true", help="disable SB3's progress bar")
    args = p.parse_args(argv)
    from nms_gym._config import ConfigError

    try:
        train(args.config, args.out, args.set, progress_bar=not args.no_progress_bar)
    except ConfigError as exc:
        print(f"train.py: config error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
