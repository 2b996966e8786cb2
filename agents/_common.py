"""Shared pieces of agents/train.py and agents/evaluate.py: the typed config, run bundles, policies.

A run bundle (the ``--out DIR`` of train.py) holds everything needed to reproduce and re-evaluate a run:

    config.json          the resolved config (after --set overrides)
    config_source.toml   the config file as given (of the latest training segment when resumed)
    command.txt          the command line (one line per training segment: the first run, then each --resume)
    versions.json        python, numpy, torch, stable-baselines3, gymnasium, numba, nms_gym, platform
    policy.pt            the final policy weights (a plain state_dict; loaded with torch.load(weights_only=True))
    normalization.json   the observation-normalisation statistics (mean, var, count, clip_obs, epsilon) — no pickle;
                         present if and only if the config says normalize_obs = true
    model.zip            the SB3 model, for continuing training (train.py --resume; not needed for evaluation)
    training.json        wall_s (all segments), timesteps (the total), resumed_from (the totals each --resume began at)
    evaluations.npz      periodic evaluations (SB3 EvalCallback), monitor.csv episode returns, tb/ TensorBoard
    checkpoints/         SB3 checkpoints (if checkpoint_freq > 0; their VecNormalize files are pickles: trusted only)
    evaluation.json      final deterministic evaluation of the agent and of the constant and random baselines
    learning_curve.png   training and evaluation returns against environment steps

Loading a bundle (:func:`load_policy`, used by evaluate.py and by train.py for its final evaluation) runs no code
from it and checks every file it reads before using it: config.json is parsed strictly into :class:`TrainConfig`
(``env_id`` must be one of this package's registered ids; Gymnasium's ``module:id`` form, which imports the module,
is refused), normalization.json into :class:`NormalizationStats` (and must match the observation length), and
policy.pt must be a weights-only state dict with exactly the keys and shapes of the config's network. A bad file is
a :class:`BundleError` (a :class:`ConfigError`) naming the file and the field; a missing one a FileNotFoundError.
train.py writes a bundle into a temporary sibling folder and renames it onto DIR only when it is complete.
"""

from __future__ import annotations

import inspect
import json
import os
import platform
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from nms_gym._config import ConfigError, apply_overrides, from_mapping, read_toml, to_dict  # noqa: E402

EVAL_SEED = 10_000  # evaluation episodes use seeds EVAL_SEED + i, never seen in training (training seeds are small)


class BundleError(ConfigError):
    """A run bundle's file is malformed or inconsistent with its config.json; the message names the file and field."""


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (what the scripts print for a config or bundle error)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def registered_env_ids() -> list[str]:
    """This package's env ids: the keys of ``nms_gym.ENV_VARIANTS`` and the ids under ``nms_gym/`` in Gymnasium's."""
    from gymnasium.envs.registration import registry

    import nms_gym

    ours = {k for k in registry if k.startswith("nms_gym/") and ":" not in k}
    return sorted(set(nms_gym.ENV_VARIANTS) | ours)


def _check_env_id(env_id: str) -> None:
    valid = registered_env_ids()
    if ":" in env_id:  # Gymnasium's "module:id" form imports the module before looking the id up
        module = env_id.split(":", 1)[0]
        raise ConfigError(f"TrainConfig.env_id: {env_id!r} has a module part ({module!r}:), which Gymnasium would "
                          f"import; only this package's registered ids are allowed: {valid}")  # fmt: skip
    if env_id not in valid:
        raise ConfigError(f"TrainConfig.env_id: unknown id {env_id!r}; valid ids: {valid}")


@dataclass(frozen=True)
class PolicyConfig:
    net_arch: tuple[int, ...] = (64, 64)  # hidden layer sizes (actor and critic alike)
    activation: Literal["tanh", "relu", "elu"] = "tanh"
    log_std_init: float | None = None  # initial log std of the Gaussian policy (None = the algorithm's default)


MAX_N_ENVS = 1024
"""The most parallel envs a run may ask for: one rollout is n_envs x n_steps env steps (PPO's 2048 x 1024 is 2 M),
already beyond one CPU machine; more is a typing error [design]."""
MAX_EVAL_EPISODES = 10_000
"""The most evaluation episodes per evaluation [design]."""


@dataclass(frozen=True)
class TrainConfig:
    """One training run. ``hyperparams`` go to the SB3 algorithm's constructor and are checked against it.

    ``env_id`` must be one of this package's registered ids (:func:`registered_env_ids`); checked here, so no loader
    of a config (train.py, evaluate.py, a bundle) imports or builds anything for a bad one.
    """

    algo: Literal["PPO", "SAC"]
    env_id: str
    total_timesteps: int
    seed: int
    n_envs: int = 8
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    normalize_obs: bool = True
    normalize_reward: bool = False
    eval_freq: int = 20_000  # environment steps between periodic evaluations (0 = none)
    eval_episodes: int = 8
    checkpoint_freq: int = 0  # environment steps between checkpoints (0 = none)
    torch_threads: int = 1  # 1 keeps runs bit-reproducible
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    hyperparams: dict[str, Any] = field(default_factory=dict)
    curriculum: dict[str, Any] = field(default_factory=dict)  # nms_gym.envs.sb3.AidCurriculum's arguments ({} = none)

    def __post_init__(self) -> None:
        _check_env_id(self.env_id)
        for name in ("total_timesteps", "n_envs", "eval_episodes", "torch_threads"):
            if getattr(self, name) < 1:
                raise ConfigError(f"TrainConfig.{name}: must be >= 1, got {getattr(self, name)}")
        for name, most in (("n_envs", MAX_N_ENVS), ("eval_episodes", MAX_EVAL_EPISODES)):  # (not torch_threads:
            # a bundle trained on a larger machine must still load here)
            if getattr(self, name) > most:
                raise ConfigError(f"TrainConfig.{name}: must be <= {most}, got {getattr(self, name)}")
        for name in ("eval_freq", "checkpoint_freq", "seed"):
            if getattr(self, name) < 0:
                raise ConfigError(f"TrainConfig.{name}: must be >= 0, got {getattr(self, name)}")
        if any(h < 1 for h in self.policy.net_arch):
            raise ConfigError(
                f"TrainConfig.policy.net_arch: layer sizes must be >= 1, got {list(self.policy.net_arch)}"
            )
        if self.curriculum:
            import inspect

            from nms_gym.envs.sb3 import AidCurriculum

            known = set(inspect.signature(AidCurriculum).parameters) - {"verbose"}
            unknown = sorted(set(self.curriculum) - known)
            if unknown:
                raise ConfigError(f"TrainConfig.curriculum: unknown argument(s) {unknown}; valid: {sorted(known)}")
            try:
                AidCurriculum(**self.curriculum)
            except ValueError as exc:
                raise ConfigError(f"TrainConfig.curriculum: {exc}") from None
        valid = algo_hyperparameters(self.algo)
        unknown = sorted(set(self.hyperparams) - valid)
        if unknown:
            raise ConfigError(
                f"TrainConfig.hyperparams: unknown {self.algo} argument(s) {unknown}; valid: {sorted(valid)}"
            )


@dataclass(frozen=True)
class NormalizationStats:
    """normalization.json: VecNormalize's observation statistics, all evaluation needs of it (JSON, no pickle)."""

    mean: tuple[float, ...]
    var: tuple[float, ...]
    count: float
    clip_obs: float
    epsilon: float

    def __post_init__(self) -> None:
        if len(self.var) != len(self.mean):
            raise ConfigError(f"var: {len(self.var)} values but mean has {len(self.mean)}")
        for i, v in enumerate(self.var):
            if v < 0:
                raise ConfigError(f"var[{i}]: must be >= 0, got {v}")
        for name in ("count", "clip_obs", "epsilon"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name}: must be > 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class TrainingRecord:
    """training.json."""

    wall_s: float  # training wall time, all segments
    timesteps: int  # environment steps trained, in total
    resumed_from: tuple[int, ...] = ()  # the totals at which each --resume segment began


def _parse(cls, data: Any, where: str):
    """``from_mapping`` with every message naming ``where`` (the file); errors of a bundle file are BundleErrors."""
    try:
        return from_mapping(cls, data, where=where)
    except ConfigError as exc:
        msg = str(exc)
        error = BundleError if where.endswith(".json") else ConfigError
        raise error(msg if msg.startswith(where) else f"{where}: {msg}") from None


def algo_class(name: str):
    import stable_baselines3 as sb3

    return {"PPO": sb3.PPO, "SAC": sb3.SAC}[name]


_MANAGED = {"policy", "env", "seed", "device", "verbose", "tensorboard_log", "policy_kwargs", "_init_setup_model"}


def algo_hyperparameters(name: str) -> set[str]:
    """Constructor arguments of the SB3 algorithm that a config may set."""
    return set(inspect.signature(algo_class(name).__init__).parameters) - _MANAGED - {"self"}


def load_config(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> TrainConfig:
    """Read a config TOML and apply ``key=value`` overrides (values parsed as TOML literals, else strings)."""
    data = apply_overrides(read_toml(path), overrides)
    return _parse(TrainConfig, data, Path(path).name)


def config_to_json(cfg: TrainConfig) -> dict[str, Any]:
    return to_dict(cfg)


def config_from_json(data: dict[str, Any]) -> TrainConfig:
    return _parse(TrainConfig, data, "config.json")


def read_json(path: Path) -> Any:
    """A bundle's JSON file: FileNotFoundError naming it if missing, BundleError naming it if not valid JSON."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: missing") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BundleError(f"{path.name}: unreadable: {one_line(exc)}") from None
    try:
        return json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise BundleError(f"{path.name}: invalid JSON: {one_line(exc)}") from None


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``path`` through a temporary sibling renamed onto it: readers see the old file or the new, never half."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(json.dumps(data, indent=2))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def load_bundle_config(run_dir: Path) -> TrainConfig:
    """config.json of a bundle, strictly (ConfigError naming the field; ``env_id`` checked before any import)."""
    return config_from_json(read_json(Path(run_dir) / "config.json"))


def load_normalization(run_dir: Path, cfg: TrainConfig) -> NormalizationStats | None:
    """normalization.json, required if and only if ``cfg.normalize_obs`` (a stray one is an error: which is meant?)."""
    path = Path(run_dir) / "normalization.json"
    if not cfg.normalize_obs:
        if path.exists():
            raise BundleError("normalization.json: present, but config.json says normalize_obs = false (an ambiguous "
                              "bundle: delete the file or fix the config)")  # fmt: skip
        return None
    if not path.exists():
        raise FileNotFoundError(f"{path}: missing, but config.json says normalize_obs = true (the policy needs "
                                "the observation statistics)")  # fmt: skip
    return _parse(NormalizationStats, read_json(path), "normalization.json")


def check_normalization(stats: NormalizationStats | None, obs_shape: tuple[int, ...]) -> None:
    if stats is not None and (len(stats.mean),) != tuple(obs_shape):
        raise BundleError(f"normalization.json.mean: {len(stats.mean)} values, but the env's observations have shape "
                          f"{tuple(obs_shape)}")  # fmt: skip


def load_training_record(run_dir: Path) -> TrainingRecord | None:
    path = Path(run_dir) / "training.json"
    return _parse(TrainingRecord, read_json(path), "training.json") if path.exists() else None


def _weights_only_error(exc: BaseException) -> str:
    """The informative part of torch.load's (long, multi-line) refusal."""
    msg = str(exc)
    if "WeightsUnpickler error:" in msg:
        msg = msg.split("WeightsUnpickler error:", 1)[1].split(" Please use", 1)[0]
        msg = next((line for line in msg.splitlines() if line.strip()), msg)
    else:
        msg = next((line for line in msg.splitlines() if line.strip()), type(exc).__name__)
    msg = one_line(msg)
    return msg if len(msg) <= 200 else msg[:197] + "..."


def load_state_dict_file(path: Path, expected: Mapping[str, Any], what: str) -> dict[str, Any]:
    """A weights-only state dict from ``path``, checked against ``expected`` (names and shapes) -> BundleError."""
    import torch

    if not path.exists():
        raise FileNotFoundError(f"{path}: missing")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch.load raises many kinds (UnpicklingError, RuntimeError, EOFError, ...)
        raise BundleError(f"{path.name}: not a weights-only state dict ({_weights_only_error(exc)})") from None
    if not isinstance(state, Mapping) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise BundleError(f"{path.name}: expected a state dict (parameter name -> tensor), got {type(state).__name__}")
    missing, unexpected = sorted(set(expected) - set(state)), sorted(set(state) - set(expected))
    if missing or unexpected:
        raise BundleError(f"{path.name}: does not match {what}: missing keys {missing[:4]}"
                          f"{' ...' if len(missing) > 4 else ''}, unexpected keys {unexpected[:4]}"
                          f"{' ...' if len(unexpected) > 4 else ''}")  # fmt: skip
    for name, ref in expected.items():
        if tuple(state[name].shape) != tuple(ref.shape):
            raise BundleError(f"{path.name}: {name!r} has shape {list(state[name].shape)}, but {what} needs "
                              f"{list(ref.shape)}")  # fmt: skip
        if ref.is_floating_point() and not state[name].is_floating_point():
            raise BundleError(f"{path.name}: {name!r} has dtype {state[name].dtype}, but {what} needs {ref.dtype}")
        if state[name].is_floating_point() and not bool(torch.isfinite(state[name]).all()):
            bad = int((~torch.isfinite(state[name])).sum())
            raise BundleError(f"{path.name}: {name!r} holds {bad} non-finite value(s) (NaN or inf): a corrupt or "
                              f"diverged policy")  # fmt: skip
    return dict(state)


def versions() -> dict[str, str]:
    import gymnasium
    import numba
    import stable_baselines3
    import torch

    import nms_gym

    return {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gymnasium.__version__,
        "numba": numba.__version__,
        "nms_gym": nms_gym.__version__,
    }


def policy_kwargs(cfg: TrainConfig) -> dict[str, Any]:
    import torch.nn as nn

    act = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}[cfg.policy.activation]
    kw = {"net_arch": list(cfg.policy.net_arch), "activation_fn": act}
    if cfg.policy.log_std_init is not None:
        kw["log_std_init"] = cfg.policy.log_std_init
    return kw


def build_model(cfg: TrainConfig, env, tensorboard_log: str | None = None, seed: int | None = None):
    """A fresh SB3 model for ``cfg`` (seeded with ``seed``, default ``cfg.seed``) on ``env``."""
    import torch

    torch.set_num_threads(cfg.torch_threads)
    cls = algo_class(cfg.algo)
    return cls(
        "MlpPolicy", env, seed=cfg.seed if seed is None else seed, device="cpu", verbose=0,
        tensorboard_log=tensorboard_log, policy_kwargs=policy_kwargs(cfg), **cfg.hyperparams,
    )  # fmt: skip


def make_train_env(cfg: TrainConfig, n_envs: int | None = None, seed: int | None = None, monitor_file=None):
    """The native batched env as an SB3 VecEnv (seeded), with episode monitoring (to ``monitor_file`` if given)."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import VecMonitor

    import nms_gym  # noqa: F401
    from nms_gym.envs.sb3 import SB3VecEnv

    _check_env_id(cfg.env_id)  # defence in depth: TrainConfig.__post_init__ has checked it already
    venv = gym.make_vec(cfg.env_id, num_envs=n_envs or cfg.n_envs, vectorization_mode="vector_entry_point",
                        autoreset_mode="SameStep",  # SB3 resets in the same step
                        **cfg.env_kwargs)  # fmt: skip
    env = SB3VecEnv(venv)
    env.seed(cfg.seed if seed is None else seed)
    return VecMonitor(env, filename=None if monitor_file is None else str(monitor_file))


def build_checked(cfg: TrainConfig, where: str):
    """(1-env VecEnv, model) for ``cfg``; an env or model that cannot be built from its values is a ConfigError.

    Bad ``env_kwargs`` or ``hyperparams`` values (right keys, wrong values) surface only here, as the env's or SB3's
    TypeError/ValueError/AssertionError; ``where`` (the config's file) labels them. The caller closes the env.
    """
    try:
        env = make_train_env(cfg, n_envs=1)
    except (TypeError, ValueError, AssertionError) as exc:
        error = BundleError if where.endswith(".json") else ConfigError
        raise error(f"{where}: env {cfg.env_id!r} cannot be built from env_kwargs {cfg.env_kwargs}: "
                    f"{one_line(exc)}") from exc  # fmt: skip
    try:
        return env, build_model(cfg, env)
    except (TypeError, ValueError, AssertionError) as exc:
        env.close()
        error = BundleError if where.endswith(".json") else ConfigError
        raise error(f"{where}: the {cfg.algo} model cannot be built from policy/hyperparams: {one_line(exc)}") from exc


def save_normalization(vecnorm, path: Path) -> None:
    rms = vecnorm.obs_rms
    path.write_text(json.dumps({
        "mean": rms.mean.tolist(), "var": rms.var.tolist(), "count": float(rms.count),
        "clip_obs": float(vecnorm.clip_obs), "epsilon": float(vecnorm.epsilon),
    }, indent=1))  # fmt: skip


class ObsNormalizer:
    """Observation normalisation with frozen statistics (what VecNormalize does at evaluation time)."""

    def __init__(self, stats: NormalizationStats | None):
        self.stats = stats
        if stats is not None:
            self.mean = np.asarray(stats.mean)
            self.std = np.sqrt(np.asarray(stats.var) + stats.epsilon)
            self.clip = stats.clip_obs

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.stats is None:
            return obs
        return np.clip((obs - self.mean) / self.std, -self.clip, self.clip).astype(np.float32)


def load_policy(run_dir: Path):
    """(config, policy function obs -> action) from a bundle; weights-only, no pickle, every file checked.

    Raises FileNotFoundError (config.json, policy.pt, or normalization.json when normalize_obs, missing) or
    BundleError/ConfigError (naming the file and field) before the policy is used; config.json is validated before
    anything is imported or built.
    """
    run_dir = Path(run_dir)
    cfg = load_bundle_config(run_dir)
    stats = load_normalization(run_dir, cfg)
    if not (run_dir / "policy.pt").exists():
        raise FileNotFoundError(f"{run_dir / 'policy.pt'}: missing")
    env, model = build_checked(cfg, "config.json")
    try:
        check_normalization(stats, env.observation_space.shape)
        what = f"config.json's network ({cfg.algo}, net_arch {list(cfg.policy.net_arch)})"
        state = load_state_dict_file(run_dir / "policy.pt", model.policy.state_dict(), what)
        try:
            model.policy.load_state_dict(state)
        except (RuntimeError, ValueError, TypeError) as exc:  # a backstop: the names and shapes were checked above
            raise BundleError(f"policy.pt: does not load into {what}: {one_line(exc)[:200]}") from None
        model.policy.set_training_mode(False)
    finally:
        env.close()
    norm = ObsNormalizer(stats)

    def policy(obs: np.ndarray) -> np.ndarray:
        action, _ = model.predict(norm(obs), deterministic=True)
        return action

    return cfg, policy


def evaluate_bundle(cfg: TrainConfig, policy, episodes: int) -> dict[str, Any]:
    """Deterministic evaluation of the agent and the id's baselines (:func:`nms_gym.evaluation.baselines`)."""
    from nms_gym.evaluation import baselines, evaluate_policy

    kw = {"env_id": cfg.env_id, "episodes": episodes, "seed": EVAL_SEED, "env_kwargs": cfg.env_kwargs}
    out = {"env_id": cfg.env_id, "env_kwargs": cfg.env_kwargs, "episodes": episodes, "eval_seed": EVAL_SEED,
           "agent": evaluate_policy(policy, **kw)}  # fmt: skip
    import gymnasium as gym

    probe = gym.make(cfg.env_id, **cfg.env_kwargs)
    action_dim = int(probe.action_space.shape[0])
    probe.close()
    for name, base in baselines(cfg.env_id, EVAL_SEED, action_dim).items():
        out[name] = evaluate_policy(base, **kw)
    return out


def controllers(result: dict[str, Any]) -> list[str]:
    """The controllers of an evaluation: ``agent`` and the ``*_baseline`` entries, in order."""
    return ["agent", *(k for k in result if k.endswith("_baseline"))]


SUMMARY_KEYS = ("return", "period_error", "amplitude_error", "effort", "clinical_hip_rom_rad", "clinical_cycle_time_cv",
                "clinical_beta_rms", "clinical_stimulation_energy", "clinical_dbs_frequency_hz", "length_s",
                "clinical_speed_m_s", "clinical_stride_length_m", "clinical_cadence_steps_min",
                "clinical_aid_positive_work_j_per_s", "clinical_harness_impulse_pct_bw",
                "clinical_pitch_moment_rms_n_m")  # fmt: skip


def summary_table(result: dict[str, Any]) -> str:
    keys = [k for k in SUMMARY_KEYS if k in result["agent"]["mean"]]
    lines = ["| controller | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
    for name in controllers(result):
        m, s = result[name]["mean"], result[name]["sd"]
        lines.append(f"| {name} | " + " | ".join(f"{m[k]:.4g} ± {s[k]:.2g}" for k in keys) + " |")
    return "\n".join(lines)
