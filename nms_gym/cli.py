"""``nms-gym`` command line: ``reproduce``, ``walk``, ``bg`` and ``demo`` (each ``--out DIR``), and ``warmup``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np


class _Progress:
    """A plain-text progress bar (tqdm when installed)."""

    def __init__(self, total: float, desc: str):
        try:
            from tqdm import tqdm

            self._bar = tqdm(
                total=round(total, 3), desc=desc, unit="sim-s", bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} s"
            )
        except ImportError:  # pragma: no cover
            self._bar = None
        self._last = 0.0

    def __call__(self, t: float) -> None:
        if self._bar is not None and t - self._last >= 0.5:
            self._bar.update(round(t - self._last, 3))
            self._last = t

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


class UsageError(ValueError):
    """A command-line argument that cannot be used (reported as one ``error:`` line, exit status 2)."""


EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, the shells' convention


def _out_dir(value: str, flag: str = "--out") -> Path:
    """``value`` as an output directory that exists and is writable (made if missing), checked before any run."""
    if not isinstance(value, str) or not value.strip():
        raise UsageError(f"{flag}: expected a directory path, got {value!r}")
    out = Path(value)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{flag}: {out} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".nms_gym_write_probe_{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise UsageError(f"{flag}: {out} is not a writable directory ({exc.strerror or exc})") from None
    return out


def _finite(values: Sequence[float], flag: str, low: float = -math.inf, positive: bool = False) -> None:
    for v in values:
        if not math.isfinite(v) or v < low or (positive and v <= 0):
            need = "positive" if positive else f">= {low:g}" if math.isfinite(low) else "finite"
            raise UsageError(f"{flag}: expected {need} finite numbers, got {v!r}")


def _write_partial(out: Path, doc: dict) -> Path:
    """``metrics.json`` of an interrupted run: what was measured so far, with ``"partial": true``."""
    path = out / "metrics.json"
    path.write_text(json.dumps(_json_clean({"partial": True, **doc}), indent=2, default=_json_number))
    return path


_REPRODUCE_HELP = {
    "network": "packaged loop file: hip_swing_v1 (no ground, nms_gym/HipSwing-v1) or hip_swing (the v0 set)",
    "sigma_s": "sigma_s of the limit-cycle run and the probes (figs 5-7)",
    "cycle_duration": "simulated time of the limit-cycle run (s)",
    "duration": "simulated time of the speed-step run (s) (figs 8-9)",
    "step_time": "time of the sigma_s step (s)",
    "sigma_s_before": "sigma_s before the step",
    "sigma_s_after": "sigma_s after the step",
    "i_inj": "tonic injected current (+F, -E)",
    "i_inj_amplitude": "amplitude of a sinusoidal i_inj",
    "i_inj_frequency": "frequency of the sinusoidal i_inj (Hz)",
    "probe_duration": "simulated time of each probe run (s): SN off, +20 % drive, theta_MLR +-2, alpha_MLR 0",
}


def _reproduce_defaults() -> dict:
    """The CLI's defaults: those of :class:`nms_gym.studies.paper.HipSwingExperiment` (one source)."""
    from .studies.paper import HipSwingExperiment

    d = HipSwingExperiment()
    return {k: getattr(d, k) for k in _REPRODUCE_HELP if k in {f.name for f in dataclasses.fields(d)}}


def cmd_reproduce(args: argparse.Namespace) -> int:
    from .studies.paper import HipSwingExperiment, run_hip_swing, write_outputs

    out = _out_dir(args.out)
    exp = HipSwingExperiment(
        network=args.network,
        sigma_s=args.sigma_s,
        cycle_duration=args.cycle_duration,
        probe_duration=args.probe_duration,
        duration=args.duration,
        step_time=args.step_time,
        sigma_s_before=args.sigma_s_before,
        sigma_s_after=args.sigma_s_after,
        i_inj=args.i_inj,
        i_inj_amplitude=args.i_inj_amplitude,
        i_inj_frequency=args.i_inj_frequency,
    )
    from .loop import ClosedLoop, LoopConfig

    t0 = time.perf_counter()
    ClosedLoop(LoopConfig.packaged(exp.network)).simulate(
        0.01
    )  # compiles the kernels on a first run (numba caches them for later processes)
    print(f"kernels ready in {time.perf_counter() - t0:.1f} s")
    bar = None if args.no_progress else _Progress(exp.duration, "speed-step run")
    t0 = time.perf_counter()
    partial = {"experiment": dataclasses.asdict(exp), "interrupted_during": "the limit-cycle run (the first)",
               "speed_step_run_reached_s": 0.0}  # fmt: skip

    def progress(t: float) -> None:  # (the runs: limit cycle, speed step, probes)
        partial["speed_step_run_reached_s"] = t
        partial["interrupted_during"] = "the speed-step run (the second)"
        if t >= exp.duration - 0.5 * exp.sample_dt:
            partial["interrupted_during"] = "the probe runs (the speed-step run had ended)"
        if bar is not None:
            bar(t)

    args.partial = (out, partial)
    result = run_hip_swing(exp, progress=progress)
    args.partial = None
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - t0
    paths = write_outputs(result, out)
    simulated = exp.cycle_duration + exp.duration + 5 * exp.probe_duration
    print(f"simulated {simulated:g} s in {wall:.2f} s ({simulated / wall:.0f}x real time)")
    print(json.dumps(result.metrics, indent=2))
    print("wrote", ", ".join(str(p) for p in paths))
    return 0


_WALK_FLAGS = {"network": "--network", "duration_s": "--duration", "aid": "--aid", "sigma_s": "--sigma-s",
               "alpha_mlr": "--alpha-mlr"}  # (WalkExperiment's fields that nms-gym walk sets)


def _walk_experiment_doc(exp) -> dict:
    """The experiment as metrics.json records it (the measured window's start resolved)."""
    return {**dataclasses.asdict(exp), "settle_s": exp.settle}


def cmd_walk(args: argparse.Namespace) -> int:
    from .studies.walking import (
        WalkExperiment,
        command_sweep,
        gait_under_aid,
        largest_push,
        lowest_aid,
        simulate_walk,
        walk_metrics,
        write_walk_figures,
        write_walk_gif,
    )

    out = _out_dir(args.out)
    try:
        exp = WalkExperiment(network=args.network, duration_s=args.duration, aid=args.aid, sigma_s=args.sigma_s,
                             alpha_mlr=args.alpha_mlr)  # fmt: skip
    except ValueError as exc:  # name the flag, not the field
        message = str(exc)
        for field, flag in _WALK_FLAGS.items():
            message = message.replace(f"WalkExperiment.{field}:", f"{flag}:")
        raise UsageError(message) from None
    cfg = exp.config()  # the network file: read and checked here, before anything runs
    exp.check_recording(cfg)
    if not args.quick:
        _finite(args.sweep_sigma_s, "--sweep-sigma-s", positive=True)
        _finite(args.sweep_alpha_mlr, "--sweep-alpha-mlr", low=0.0)
    if simulate_walk(dataclasses.replace(exp, duration_s=0.01)).interrupted:  # compiles on a first run (then cached)
        raise KeyboardInterrupt
    t0 = time.perf_counter()
    run = simulate_walk(exp)
    wall = time.perf_counter() - t0
    metrics: dict = walk_metrics(run)
    metrics["fall_reason"] = run.fall_reason
    if run.interrupted:
        path = _write_partial(out, {"experiment": _walk_experiment_doc(exp), "interrupted_at_s": run.walked_s,
                                    "metrics": metrics})  # fmt: skip
        print(f"nms-gym: interrupted at t = {run.walked_s:.2f} s of {exp.duration_s:g} s; wrote {path} (partial)",
              file=sys.stderr)  # fmt: skip
        return EXIT_INTERRUPTED
    print(f"walked {run.walked_s:.2f} of {exp.duration_s:g} s in {wall:.2f} s ({run.walked_s / wall:.0f}x real time)"
          + (f"; fell: {run.fall_reason}" if run.fell else ""))  # fmt: skip
    args.partial = (out, {"experiment": _walk_experiment_doc(exp), "metrics": metrics,
                          "interrupted_during": "the figures or the studies (aid search, pushes, command sweep)"})
    paths = write_walk_figures(run, out)
    try:
        paths.append(write_walk_gif(run, out / "walk.gif"))
    except ImportError:  # pragma: no cover - Pillow missing
        pass
    extra: dict = {}
    if not args.quick:
        metrics["lowest_aid_walking_60s"] = lowest_aid(exp)  # the legs did the work (walks)
        metrics["lowest_aid_gait_60s"] = lowest_aid(exp, criterion=gait_under_aid)  # any gait, the aid's share free
        for name, direction in (("largest_push_forward_n", 1.0), ("largest_push_backward_n", -1.0)):
            metrics[name], metrics["push_time_s"] = largest_push(exp, direction)
            metrics[f"{name}_under_aid"], _ = largest_push(exp, direction, criterion=gait_under_aid)
        rows = command_sweep(dataclasses.replace(exp, duration_s=30.0), sigma_s=tuple(args.sweep_sigma_s),
                             alpha_mlr=tuple(args.sweep_alpha_mlr))  # fmt: skip
        extra["command_sweep"] = rows
        paths.append(_write_sweep(rows, out))
    sigma_used = [c.sigma_s for c in exp.commands(run.loop)]
    doc = {"experiment": {**_walk_experiment_doc(exp), "aid": run.aid.aid if run.aid else 0.0,
                          "sigma_s_per_cpg": sigma_used},
           "metrics": metrics, **extra}  # fmt: skip
    args.partial = None
    (out / "metrics.json").write_text(json.dumps(_json_clean(doc), indent=2, default=_json_number))
    print(json.dumps(_json_clean(metrics), indent=2, default=_json_number))
    print("wrote", out / "metrics.json", "and", ", ".join(p.name for p in paths))
    return 0


def _json_number(v):
    return float(v)


def _json_clean(v):
    """NaN/inf as null (JSON has no NaN), recursively."""
    if isinstance(v, dict):
        return {k: _json_clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_clean(x) for x in v]
    if isinstance(v, float | np.floating) and not np.isfinite(v):
        return None
    return v


def _write_sweep(rows: list[dict], out: Path) -> Path:
    """The speed-from-command table (CSV) and its figure; returns the figure's path."""
    from .studies.plotting import new_figure

    keys = list(rows[0]) if rows else []
    (out / "speed_table.csv").write_text(
        ",".join(keys) + "\n" + "".join(",".join(str(r[k]) for k in keys) + "\n" for r in rows)
    )
    fig, axs = new_figure(1, 2, figsize=(10, 3.8))
    for ax, knob in zip(axs, ("sigma_s", "alpha_mlr"), strict=True):
        sel = [r for r in rows if r["knob"] == knob and r["walks"]]
        v = [r["value"] for r in sel]
        ax.plot(v, [r["speed_m_s"] for r in sel], "o-", label="speed (m/s)")
        ax.plot(v, [r["stride_length_m"] for r in sel], "s-", label="stride length (m)")
        ax.plot(v, [r["cadence_steps_min"] / 100.0 for r in sel], "^-", label="cadence (100 steps/min)")
        failed = [r["value"] for r in rows if r["knob"] == knob and not r["walks"]]
        if failed:
            ax.plot(failed, [0.0] * len(failed), "rx", label="fell or did not walk")
        ax.set_xlabel(knob.replace("alpha_mlr", "alpha_MLR"))
        ax.legend(frameon=False, fontsize=8)
    fig.tight_layout()
    path = out / "walk_speed_command.png"
    fig.savefig(path, dpi=110)
    return path


def warm_up(log=print) -> float:
    """Compile (or load from numba's cache) every kernel a user may call: the body, the CPG, the closed loop, the
    engine with every registered id (single and native vector env), the metrics and the basal ganglia. Returns the
    seconds it took (about 3 minutes the first time on a 2-core machine, about a second once cached). ``log``
    gets one line per part, with its number, the number of parts and the time since the start."""
    import gymnasium as gym

    import nms_gym

    from . import _compile
    from .bg import BGCircuit, BGParams
    from .body import Gait2de, simulate
    from .loop import ClosedLoop
    from .neural import CPGParams, simulate_cpg
    from .studies.walking import WalkExperiment, simulate_walk

    def body() -> None:
        for model in (Gait2de(), Gait2de(fixed_trunk=(0.0, 1.0, 0.0))):
            x = model.initial_state()
            model.dynamics(x, np.zeros(16))
            model.dynamics(np.stack([x, x]), np.zeros((2, 16)))
            model.lce_jacobian_diagonal(x, np.zeros(16))
            for method in ("ros2", "rk4"):
                simulate(model, x, lambda t: np.zeros(16), 0.01, method=method)

    def loop() -> None:
        simulate_cpg(CPGParams(), t_end=0.01)
        ClosedLoop().simulate(0.01)

    def env(env_id: str) -> None:
        e = gym.make(env_id)
        e.reset(seed=0)
        e.step(e.action_space.sample())
        venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=2)
        venv.reset(seed=0)
        for _ in range(3):
            venv.step(venv.action_space.sample())

    def bg() -> None:
        circuit = BGCircuit(BGParams(), n_envs=1)
        circuit.reset(seed=0)
        circuit.step(np.full((1, BGParams().n_channels), 10.0))

    parts = [("body (gait2de, simulate)", body), ("CPG, closed loop", loop),
             ("walking network (free body)", lambda: simulate_walk(WalkExperiment(duration_s=0.01)))]
    parts += [(env_id, lambda env_id=env_id: env(env_id)) for env_id in nms_gym.ENV_VARIANTS]
    parts.append(("basal ganglia", bg))
    t0 = time.perf_counter()
    _compile.quiet_compilation(True)  # (this command reports its own progress)
    try:
        with warnings.catch_warnings():  # (Gymnasium's "out of date" notice for the v0 ids: not news here)
            warnings.simplefilter("ignore", DeprecationWarning)
            for k, (name, fn) in enumerate(parts, 1):
                fn()
                log(f"  [{k:2d}/{len(parts)}] {name:<34} ready at {time.perf_counter() - t0:6.1f} s")
    finally:
        _compile.quiet_compilation(False)
    return time.perf_counter() - t0


def cmd_warmup(args: argparse.Namespace) -> int:
    log = (lambda _msg: None) if args.quiet else print
    log("nms-gym warmup: compiling the kernels (about 3 minutes on 2 cores, once per machine and source version; "
        "then cached)")  # fmt: skip
    wall = warm_up(log)
    print(f"nms-gym warmup: kernels ready in {wall:.1f} s")
    return 0


def cmd_bg(args: argparse.Namespace) -> int:
    from .studies.bg_validation import run_bg_experiment

    out = _out_dir(args.out)
    t0 = time.perf_counter()
    args.partial = (out, {"interrupted_during": "the basal-ganglia validation runs"})
    result = run_bg_experiment(out)
    args.partial = None
    m = result["metrics"]
    print(f"basal-ganglia validation in {time.perf_counter() - t0:.1f} s -> {args.out}")
    print(json.dumps({k: m[k] for k in ("beta_peak_hz", "beta_power", "beta_power_dbs", "selection_correct")},
                     indent=2))  # fmt: skip
    return 0


def body_demo(out: Path) -> dict[str, float]:
    """Trunk-fixed leg swing under a prescribed alternating Iliopsoas/Glutei excitation (body only)."""
    from .body import Gait2de, layout, simulate
    from .body.excitations import alternating_hip_swing as excitation

    model = Gait2de(fixed_trunk=(0.0, 1.0, 0.0))
    il, gl = layout.muscle_index("R_Iliopsoas"), layout.muscle_index("R_Glutei")

    simulate(model, model.initial_state(), excitation, 0.01)  # compiles the kernels on a first run (then cached)
    t0 = time.perf_counter()
    t, X = simulate(model, model.initial_state(), excitation, 5.0, sample_dt=0.005)
    wall = time.perf_counter() - t0
    summary = {
        "duration_s": 5.0,
        "wall_s": wall,
        "real_time_factor": 5.0 / wall,
        "hip_min_rad": float(X[:, 3].min()),
        "hip_max_rad": float(X[:, 3].max()),
        "knee_min_rad": float(X[:, 4].min()),
        "knee_max_rad": float(X[:, 4].max()),
    }
    try:
        from .studies.plotting import new_figure

        fig, axs = new_figure(2, 1, figsize=(7, 5), sharex=True)
        U = np.array([excitation(tt) for tt in t])
        axs[0].plot(t, U[:, il], color="tab:red", label="Iliopsoas")
        axs[0].plot(t, U[:, gl], color="tab:blue", label="Glutei")
        axs[0].set_ylabel("excitation (1)")
        axs[0].legend(frameon=False)
        for j, name in ((3, "hip"), (4, "knee"), (5, "ankle")):
            axs[1].plot(t, X[:, j], label=name)
        axs[1].set_ylabel("joint angle (rad)")
        axs[1].set_xlabel("time (s)")
        axs[1].legend(frameon=False)
        axs[0].set_title("gait2de, trunk held: prescribed alternating hip-muscle excitation")
        fig.tight_layout()
        out.mkdir(parents=True, exist_ok=True)
        fig.savefig(out / "body_demo.png", dpi=110)
    except ImportError:  # pragma: no cover
        pass
    return summary


def cmd_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    print("== 1. body only: gait2de with the trunk held, prescribed excitation ==")
    summary = body_demo(out)
    print(json.dumps(summary, indent=2))
    print(f"wrote {out / 'body_demo.png'}")
    print("== 2. the seed paper's closed-loop experiment (CPG -> muscles -> hip -> SN) ==")
    ns = argparse.Namespace(
        out=str(out / "reproduce"), **_reproduce_defaults(), no_progress=False
    )  # fmt: skip
    code = cmd_reproduce(ns)
    if code:
        return code
    print("== 3. bilateral CPG walking on the free body with the equilibrium aid (20 s; `nms-gym walk` for all) ==")
    walk = argparse.Namespace(out=str(out / "walk"), network="walk", duration=20.0, aid=None, sigma_s=None,
                              alpha_mlr=1.0, sweep_sigma_s=[], sweep_alpha_mlr=[], quick=True)  # fmt: skip
    return cmd_walk(walk)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``nms-gym`` console script."""
    p = argparse.ArgumentParser(prog="nms-gym", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("reproduce", help="run the seed paper's hip-swing experiment and write figs 5-9 + metrics.json")
    r.add_argument("--out", required=True, help="output directory")
    from .loop.config import PACKAGED_NETWORKS

    defaults = _reproduce_defaults()
    for name, help_ in _REPRODUCE_HELP.items():
        kw = {"choices": [n for n in PACKAGED_NETWORKS if n.startswith("hip_swing")]} if name == "network" \
            else {"type": float}  # fmt: skip
        flag = f"--{name.replace('_', '-')}"
        r.add_argument(flag, default=defaults[name], help=f"{help_} (default {defaults[name]})", **kw)
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_reproduce)
    w = sub.add_parser("warmup", help="compile every kernel ahead of first use (numba caches them)")
    w.add_argument("--quiet", action="store_true", help="only the final line")
    w.set_defaults(func=cmd_warmup)
    b = sub.add_parser("bg", help="the basal-ganglia circuit's validation (dopamine sweep, beta, DBS, selection)")
    b.add_argument("--out", required=True, help="output directory (figures and metrics.json)")
    b.set_defaults(func=cmd_bg)
    wk = sub.add_parser("walk", help="bilateral CPG walking on the free body: figures, walk.gif and metrics.json")
    wk.add_argument("--out", required=True, help="output directory")
    wk.add_argument("--network", default="walk", help="packaged walking network or a network file (default walk)")
    wk.add_argument("--duration", type=float, default=60.0, help="simulated time (s) (default 60)")
    wk.add_argument("--aid", type=float, default=None, help="equilibrium-aid level in [0, 1] (default: the network's)")
    wk.add_argument("--sigma-s", type=float, default=None, help="sigma_s of every CPG (default: each CPG's own)")
    wk.add_argument("--alpha-mlr", type=float, default=1.0, help="alpha_MLR of every CPG (default 1)")
    wk.add_argument("--sweep-sigma-s", type=float, nargs="*", default=[9.0, 10.0, 10.5, 11.0, 12.0, 13.0, 14.0],
                    help="sigma_s values of the speed-from-command sweep")  # fmt: skip
    wk.add_argument("--sweep-alpha-mlr", type=float, nargs="*", default=[0.8, 0.9, 0.95, 1.0, 1.05, 1.1, 1.2],
                    help="alpha_MLR values of the speed-from-command sweep")  # fmt: skip
    wk.add_argument("--quick", action="store_true", help="the walk only: no aid search, pushes or command sweep")
    wk.set_defaults(func=cmd_walk)
    d = sub.add_parser("demo", help="body-only demo and the paper's experiment (make demo adds a short PPO run)")
    d.add_argument("--out", default="demo_out", help="output directory")
    d.set_defaults(func=cmd_demo)
    args = p.parse_args(argv)
    args.partial = None  # (out dir, what was measured so far) while a long run is in progress
    try:
        return args.func(args)
    except ValueError as exc:  # bad arguments or data (ConfigError, RecordingTooLarge, UsageError are ValueErrors)
        print(f"nms-gym {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        where = ""
        if args.partial is not None:
            out, doc = args.partial
            try:
                where = f"; wrote {_write_partial(out, doc)} (partial)"
            except OSError:  # pragma: no cover - the directory went away meanwhile
                pass
        print(f"nms-gym {args.command}: interrupted{where}", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
