"""Train an SB3 agent as a surrogate basal ganglia on an nms_gym env, and write a reproducible run bundle.

    python agents/train.py configs/agents/ppo_hip_swing.toml --out runs/ppo0 [--set key=value ...]
    python agents/train.py configs/agents/ppo_hip_swing.toml --out runs/ppo0 --force     # replace runs/ppo0
    python agents/train.py configs/agents/ppo_hip_swing.toml --out runs/ppo0 --resume --set total_timesteps=800000

``--set`` overrides any config field (dotted keys, TOML literals): ``--set total_timesteps=4096``,
``--set hyperparams.learning_rate=1e-4``, ``--set env_id=\"nms_gym/HipSwing-PD-moderate-v1\"``.

The bundle is written into a temporary sibling folder (``DIR.tmp-*``) and renamed onto ``--out DIR`` only when it
is complete (config, weights, statistics, model, the final evaluation and the learning curve): an error or an
interruption (Ctrl-C) removes the temporary folder and leaves DIR as it was, or absent. (A killed process leaves
its ``DIR.tmp-*`` folder behind, never a half-written DIR.) The config, the env and the model are checked before
any folder is made. A non-empty DIR is refused unless:

``--force``
    replace it (it must be a run bundle, i.e. hold a config.json: train.py does not delete other folders). The old
    folder is removed only after the new bundle is complete; between the two renames (microseconds) DIR is absent
    and the old bundle is at ``DIR.old-*``.
``--resume``
    continue the run in DIR up to the config's ``total_timesteps``, which must exceed the steps DIR's run already
    has; every other field of the config (after ``--set``) must equal DIR/config.json.

    What resume continues: every network's weights and the optimiser states (from model.zip, read weights-only:
    SB3's pickled entries in it are not loaded); the step count (``num_timesteps``: logging, checkpoint names,
    the evaluations' x axis and the schedules' progress go on from it; the progress of a schedule is measured
    against the new total, so a non-constant learning-rate or clip-range schedule is not where an uninterrupted run
    of that total would have been — the shipped configs use constants); the observation-normalisation statistics
    (normalization.json: mean, var, count, clip_obs, epsilon); and the records: monitor.csv, evaluations.npz, tb/,
    checkpoints/, command.txt and training.json (wall time summed, ``resumed_from``) are extended, not restarted.

    What it does not continue: the environments' state and RNG streams (the training envs are reset and seeded with
    ``seed + steps done``; episodes in progress are dropped; the evaluation env restarts from ``seed + 1000000``);
    the algorithm's RNG (re-seeded with ``seed + steps done``); PPO's partial rollout; the reward-normalisation
    statistics of ``normalize_reward = true`` (not stored in the bundle; they start afresh); SAC's replay buffer
    (not stored: a resumed SAC starts with an empty buffer, and since ``learning_starts`` counts total steps its
    updates begin at once). So a resumed run is reproducible but not bit-identical to an uninterrupted one.

Config and bundle errors print one line, ``train.py: error: ...``, and exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import sys
import tempfile
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from _common import (
    BundleError,
    ConfigError,
    NormalizationStats,
    TrainConfig,
    build_checked,
    build_model,
    check_normalization,
    config_to_json,
    evaluate_bundle,
    load_bundle_config,
    load_config,
    load_normalization,
    load_policy,
    load_training_record,
    make_train_env,
    one_line,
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
    if mon.exists() and len(mon.read_text().splitlines()) > 2:  # a header and the column names, then rows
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
    if ax.get_legend_handles_labels()[0]:  # a run too short for an episode or an evaluation has none
        ax.legend(frameon=False, fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(run_dir / "learning_curve.png", dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------------------ --out checks


def check_out(run: Path, force: bool, resume: bool) -> bool:
    """Refuse a bad ``--out`` before anything is made; True if DIR holds a run that the new bundle replaces."""
    if force and resume:
        raise ConfigError("--force and --resume exclude each other")
    if run.exists() and not run.is_dir():
        raise BundleError(f"--out {run}: exists and is not a directory")
    nonempty = run.is_dir() and any(run.iterdir())
    if resume:
        if not nonempty:
            raise FileNotFoundError(f"--resume: {run} holds no run to continue (it is empty or absent)")
        return True
    if nonempty and not force:
        raise BundleError(f"--out {run}: not empty (a previous run?); pass --force to replace it or --resume to "
                          "continue training it")  # fmt: skip
    if nonempty and not (run / "config.json").is_file():
        raise BundleError(f"--force: {run} is not a run bundle (no config.json); refusing to delete it: remove it "
                          "yourself or choose another --out")  # fmt: skip
    return nonempty


@dataclass
class Resume:
    """What ``--resume`` takes from the bundle in DIR (all of it read without unpickling, all of it checked)."""

    timesteps: int  # model.zip's num_timesteps
    n_updates: int
    wall_s: float
    resumed_from: tuple[int, ...]
    stats: NormalizationStats | None
    params: dict  # model.zip's state dicts (policy, optimisers), loaded weights-only
    variables: dict  # model.zip's other tensors (SAC's log_ent_coef)
    evaluations: dict[str, np.ndarray] | None  # evaluations.npz
    monitor: list[str]  # monitor.csv's lines
    command: str  # command.txt


def _model_zip_counts(path: Path) -> tuple[int, int]:
    """(num_timesteps, _n_updates) from model.zip's JSON ``data`` entry (read as JSON: its pickled values are not)."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing (--resume continues training from it)")
    try:
        with zipfile.ZipFile(path) as zf:
            data = json.loads(zf.read("data"))
    except (zipfile.BadZipFile, KeyError, OSError, ValueError) as exc:
        raise BundleError(f"model.zip: not an SB3 model archive ({one_line(exc)})") from None
    counts = []
    for key in ("num_timesteps", "_n_updates"):
        value = data.get(key, 0) if isinstance(data, dict) else None
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise BundleError(f"model.zip: data.{key}: expected an integer >= 0, got {value!r}")
        counts.append(value)
    return counts[0], counts[1]


def _read_evaluations(path: Path, episodes: int) -> dict[str, np.ndarray] | None:
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as d:
            ev = {k: np.asarray(d[k]) for k in ("timesteps", "results", "ep_lengths")}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise BundleError(f"evaluations.npz: unreadable ({one_line(exc)})") from None
    n = len(ev["timesteps"])
    for key, shape in (("timesteps", (n,)), ("results", (n, episodes)), ("ep_lengths", (n, episodes))):
        if ev[key].shape != shape or not np.issubdtype(ev[key].dtype, np.number):
            raise BundleError(f"evaluations.npz: {key}: expected numbers of shape {shape}, got {ev[key].dtype} "
                              f"{ev[key].shape}")  # fmt: skip
    return ev


def _read_monitor(path: Path) -> list[str]:
    """monitor.csv's lines, checked (a header comment, the column names, then rows of three numbers)."""
    if not path.exists():
        return []
    lines = path.read_text(errors="replace").splitlines()
    if len(lines) < 2 or not lines[0].startswith("#") or lines[1] != "r,l,t":
        raise BundleError("monitor.csv: expected a '#{...}' header line and the column line 'r,l,t'")
    for i, line in enumerate(lines[2:], start=3):
        try:
            values = [float(v) for v in line.split(",")]
        except ValueError:
            values = []
        if len(values) != 3 or not all(np.isfinite(values)):
            raise BundleError(f"monitor.csv: line {i}: expected three numbers r,l,t, got {line[:80]!r}")
    return lines


def load_resume(run: Path, cfg: TrainConfig) -> Resume:
    """Check that DIR's run can be continued with ``cfg`` and read what resuming needs (before anything is made)."""
    from stable_baselines3.common.save_util import load_from_zip_file

    old = load_bundle_config(run)
    new_d, old_d = config_to_json(cfg), config_to_json(old)
    new_d.pop("total_timesteps")
    old_d.pop("total_timesteps")
    differ = sorted(k for k in new_d.keys() | old_d.keys() if new_d.get(k) != old_d.get(k))
    if differ:
        raise ConfigError(f"--resume: the config differs from {run / 'config.json'} in {differ} (only "
                          "total_timesteps may change)")  # fmt: skip
    stats = load_normalization(run, old)
    timesteps, n_updates = _model_zip_counts(run / "model.zip")
    record = load_training_record(run)
    if record is not None and record.timesteps != timesteps:
        raise BundleError(f"training.json.timesteps: {record.timesteps}, but model.zip holds a model trained for "
                          f"{timesteps} steps")  # fmt: skip
    if cfg.total_timesteps <= timesteps:
        raise ConfigError(f"--resume: total_timesteps = {cfg.total_timesteps}, but the run in {run} has "
                          f"{timesteps} steps already; ask for more (--set total_timesteps=N)")  # fmt: skip
    try:
        _, params, variables = load_from_zip_file(run / "model.zip", device="cpu", load_data=False)
    except Exception as exc:  # torch.load (weights_only=True) and zipfile raise many kinds
        raise BundleError(f"model.zip: its weights do not load weights-only ({one_line(exc)[:200]})") from None
    cmd = run / "command.txt"
    resume = Resume(
        timesteps=timesteps, n_updates=n_updates, wall_s=record.wall_s if record else 0.0,
        resumed_from=record.resumed_from if record else (), stats=stats, params=params, variables=variables or {},
        evaluations=_read_evaluations(run / "evaluations.npz", cfg.eval_episodes),
        monitor=_read_monitor(run / "monitor.csv"),
        command=cmd.read_text(errors="replace") if cmd.exists() else "",
    )  # fmt: skip
    env, model = build_checked(cfg, "config.json")
    try:
        check_normalization(stats, env.observation_space.shape)
        _restore(model, resume)  # model.zip fits the config's network (the shapes do not depend on n_envs)
    finally:
        env.close()
    return resume


def _restore(model, resume: Resume) -> None:
    """Put model.zip's weights, optimiser states and step count into the freshly built ``model``."""
    import torch
    from stable_baselines3.common.save_util import recursive_setattr

    try:
        model.set_parameters(resume.params, exact_match=True, device="cpu")
    except (ValueError, RuntimeError, KeyError, TypeError, AttributeError) as exc:
        raise BundleError(f"model.zip: does not match config.json's network: {one_line(exc)[:200]}") from None
    for name in model._get_torch_save_params()[1]:  # SAC: log_ent_coef or ent_coef_tensor
        value, ref = resume.variables.get(name), getattr(model, name)
        if not isinstance(value, torch.Tensor) or value.shape != ref.shape:
            raise BundleError(f"model.zip: pytorch_variables.{name}: expected a tensor of shape {list(ref.shape)}")
        recursive_setattr(model, f"{name}.data", value.data)
    model.num_timesteps = resume.timesteps
    model._n_updates = resume.n_updates


def _merge_monitor(path: Path, old: list[str]) -> None:
    """monitor.csv = the old file's lines + the new rows (their times shifted onto the old file's start)."""
    new = path.read_text().splitlines() if path.exists() else []
    shift = 0.0
    try:
        shift = json.loads(new[0][1:])["t_start"] - json.loads(old[0][1:])["t_start"]
    except (IndexError, ValueError, KeyError, TypeError):
        pass
    rows = []
    for line in new[2:]:
        r, length, t = line.split(",")
        rows.append(f"{r},{length},{float(t) + shift:.6f}")
    path.write_text("\n".join([*old, *rows]) + "\n")


# ------------------------------------------------------------------------------------------------ training


def _write_bundle(tmp: Path, cfg: TrainConfig, config: str, progress_bar: bool, resume: Resume | None,
                  label: str) -> dict:  # fmt: skip
    """Train and write the complete bundle into ``tmp`` (``label``: the --out DIR); returns the final evaluation."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback
    from stable_baselines3.common.vec_env import VecNormalize

    done = resume.timesteps if resume else 0
    seed = cfg.seed + done
    (tmp / "config.json").write_text(json.dumps(config_to_json(cfg), indent=2))
    shutil.copyfile(config, tmp / "config_source.toml")
    previous = resume.command if resume else ""
    if previous and not previous.endswith("\n"):
        previous += "\n"
    (tmp / "command.txt").write_text(previous + shlex.join([sys.executable, *sys.argv]) + "\n")
    (tmp / "versions.json").write_text(json.dumps(versions(), indent=2))

    stats = resume.stats if resume else None
    closers, model = [], None
    try:
        env = make_train_env(cfg, seed=seed, monitor_file=tmp / "monitor.csv")
        closers.append(env)
        gamma = cfg.hyperparams.get("gamma", 0.99)
        norm_kw = {} if stats is None else {"clip_obs": stats.clip_obs, "epsilon": stats.epsilon}
        env = VecNormalize(env, norm_obs=cfg.normalize_obs, norm_reward=cfg.normalize_reward, gamma=gamma, **norm_kw)
        if stats is not None:  # checked against the observations by load_resume
            env.obs_rms.mean = np.array(stats.mean, dtype=np.float64)
            env.obs_rms.var = np.array(stats.var, dtype=np.float64)
            env.obs_rms.count = stats.count
        callbacks = []
        if cfg.eval_freq > 0:
            eval_env = VecNormalize(make_train_env(cfg, n_envs=1, seed=cfg.seed + 1_000_000), training=False,
                                    norm_obs=cfg.normalize_obs, norm_reward=False, **norm_kw)  # fmt: skip
            closers.append(eval_env)
            every = max(cfg.eval_freq // cfg.n_envs, 1)
            cb = EvalCallback(eval_env, n_eval_episodes=cfg.eval_episodes, eval_freq=every, log_path=str(tmp),
                              deterministic=True, verbose=0)  # fmt: skip
            if resume and resume.evaluations is not None:  # EvalCallback rewrites evaluations.npz from these lists
                cb.evaluations_timesteps = [int(t) for t in resume.evaluations["timesteps"]]
                cb.evaluations_results = [list(r) for r in resume.evaluations["results"]]
                cb.evaluations_length = [list(r) for r in resume.evaluations["ep_lengths"]]
            callbacks.append(cb)
        curriculum = None
        if cfg.curriculum:
            from nms_gym.envs.sb3 import AidCurriculum

            curriculum = AidCurriculum(**cfg.curriculum)
            callbacks.append(curriculum)
        if cfg.checkpoint_freq > 0:
            callbacks.append(CheckpointCallback(max(cfg.checkpoint_freq // cfg.n_envs, 1), str(tmp / "checkpoints"),
                                                save_vecnormalize=True))  # fmt: skip
        model = build_model(cfg, env, tensorboard_log=str(tmp / "tb"), seed=seed)
        if resume:
            _restore(model, resume)
        t0 = time.perf_counter()
        model.learn(cfg.total_timesteps - done, callback=CallbackList(callbacks), progress_bar=progress_bar,
                    reset_num_timesteps=resume is None)  # fmt: skip
        wall = time.perf_counter() - t0

        torch.save(model.policy.state_dict(), tmp / "policy.pt")
        model.save(tmp / "model.zip")
        if cfg.normalize_obs:
            save_normalization(env, tmp / "normalization.json")
        record = {"wall_s": (resume.wall_s if resume else 0.0) + wall, "timesteps": int(model.num_timesteps),
                  "resumed_from": [*resume.resumed_from, done] if resume else []}  # fmt: skip
        if curriculum is not None:
            record["curriculum"] = [list(h) for h in curriculum.history]  # (timestep, aid level, success rate)
        (tmp / "training.json").write_text(json.dumps(record, indent=2))
    finally:  # also on errors: no TensorBoard writer or monitor file left open on the temporary folder
        if model is not None and getattr(model, "_logger", None) is not None:
            model.logger.close()
        for e in closers:
            e.close()
    if resume and resume.monitor:
        _merge_monitor(tmp / "monitor.csv", resume.monitor)

    cfg2, policy = load_policy(tmp)  # evaluate exactly what evaluate.py will load
    result = evaluate_bundle(cfg2, policy, cfg.eval_episodes)
    result["training_wall_s"] = record["wall_s"]
    (tmp / "evaluation.json").write_text(json.dumps(result, indent=2))
    learning_curve(tmp)
    what = f"resumed {cfg.algo} on {cfg.env_id} from {done} to" if resume else f"trained {cfg.algo} on {cfg.env_id} for"
    print(f"{what} {model.num_timesteps} steps in {wall:.0f} s -> {label}")
    print(summary_table(result))
    return result


def _install(tmp: Path, run: Path, replace: bool) -> None:
    """Rename the complete bundle ``tmp`` onto ``run``; with ``replace``, the old ``run`` is removed only after."""
    if not replace:
        try:
            os.replace(tmp, run)  # DIR absent or empty: one atomic rename
        except OSError as exc:
            raise BundleError(f"--out {run}: cannot be replaced ({exc.strerror}): did another process write into "
                              "it?") from None  # fmt: skip
        return
    old = Path(tempfile.mkdtemp(prefix=f"{run.name}.old-", dir=run.parent))
    os.replace(run, old)
    try:
        os.replace(tmp, run)
    except BaseException:
        os.replace(old, run)
        raise
    shutil.rmtree(old)


def train(config: str, out: str, overrides: list[str], progress_bar: bool = True, *, force: bool = False,
          resume: bool = False) -> dict:  # fmt: skip
    """Train per ``config`` (+ ``overrides``) and write the bundle ``out`` (see the module docstring)."""
    cfg = load_config_checked(config, overrides)
    replace = check_out(Path(out), force, resume)
    state = load_resume(Path(out), cfg) if resume else None
    run = Path(os.path.abspath(out))  # absolute and normalised: run.name and run.parent are the real ones
    run.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f"{run.name}.tmp-", dir=run.parent))
    try:
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o777 & ~mask)  # mkdtemp makes 0o700; a bundle gets the permissions a mkdir would give it
        if state is not None:
            shutil.copytree(run, tmp, symlinks=True, dirs_exist_ok=True)
        result = _write_bundle(tmp, cfg, config, progress_bar, state, out)
        _install(tmp, run, replace)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return result


def load_config_checked(config: str, overrides: list[str]) -> TrainConfig:
    """The config, with its env and model built once (1 env) so that bad values are found before any folder."""
    cfg = load_config(config, overrides)
    env, _ = build_checked(cfg, Path(config).name)
    env.close()
    return cfg


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", help="configs/agents/*.toml")
    p.add_argument("--out", required=True, help="run directory (the bundle); must be empty or absent unless --force "
                   "or --resume")  # fmt: skip
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--force", action="store_true", help="replace the run bundle in --out")
    mode.add_argument("--resume", action="store_true", help="continue the run in --out up to total_timesteps")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config field")
    p.add_argument("--no-progress-bar", action="store_true", help="disable SB3's progress bar")
    args = p.parse_args(argv)
    try:
        train(args.config, args.out, args.set, progress_bar=not args.no_progress_bar, force=args.force,
              resume=args.resume)  # fmt: skip
    except (ConfigError, FileNotFoundError) as exc:  # BundleError is a ConfigError
        print(f"train.py: error: {one_line(exc)}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
