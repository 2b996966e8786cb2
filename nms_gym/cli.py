"""``nms-gym`` command line: ``reproduce``, ``walk``, ``bg`` and ``demo`` (each ``--out DIR``), and ``warmup``."""

from __future__ import annotations

import argparse
import json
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
    """The CLI's defaults: those of :class:`nms_gym.reproduce.HipSwingExperiment` (one source)."""
    import dataclasses

    from .reproduce import HipSwingExperiment

    d = HipSwingExperiment()
    return {k: getattr(d, k) for k in _REPRODUCE_HELP if k in {f.name for f in dataclasses.fields(d)}}


def cmd_reproduce(args: argparse.Namespace) -> int:
    from .reproduce import HipSwingExperiment, run_hip_swing, write_outputs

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
    result = run_hip_swing(exp, progress=bar)
    if bar is not None:
        bar.close()
    wall = time.perf_counter() - t0
    paths = write_outputs(result, args.out)
    simulated = exp.cycle_duration + exp.duration + 5 * exp.probe_duration
    print(f"simulated {simulated:g} s in {wall:.2f} s ({simulated / wall:.0f}x real time)")
    print(json.dumps(result.metrics, indent=2))
    print("wrote", ", ".join(str(p) for p in paths))
    return 0


def cmd_walk(args: argparse.Namespace) -> int:
    import dataclasses

    from .walking import (
        WalkExperiment,
        command_sweep,
        largest_push,
        lowest_aid,
        simulate_walk,
        walk_metrics,
        write_walk_figures,
        write_walk_gif,
    )

    out = Path(args.out)
    exp = WalkExperiment(network=args.network, duration_s=args.duration, aid=args.aid, sigma_s=args.sigma_s,
                         alpha_mlr=args.alpha_mlr)  # fmt: skip
    simulate_walk(dataclasses.replace(exp, duration_s=0.01))  # compiles on a first run (then cached)
    t0 = time.perf_counter()
    run = simulate_walk(exp)
    wall = time.perf_counter() - t0
    metrics: dict = walk_metrics(run)
    metrics["fall_reason"] = run.fall_reason
    print(f"walked {run.walked_s:.2f} of {exp.duration_s:g} s in {wall:.2f} s ({run.walked_s / wall:.0f}x real time)"
          + (f"; fell: {run.fall_reason}" if run.fell else ""))  # fmt: skip
    paths = write_walk_figures(run, out)
    try:
        paths.append(write_walk_gif(run, out / "walk.gif"))
    except ImportError:  # pragma: no cover - Pillow missing
        pass
    extra: dict = {}
    if not args.quick:
        metrics["lowest_aid_walking_60s"] = lowest_aid(exp)
        for name, direction in (("largest_push_forward_n", 1.0), ("largest_push_backward_n", -1.0)):
            metrics[name], metrics["push_time_s"] = largest_push(exp, direction)
        rows = command_sweep(dataclasses.replace(exp, duration_s=30.0), sigma_s=tuple(args.sweep_sigma_s),
                             alpha_mlr=tuple(args.sweep_alpha_mlr))  # fmt: skip
        extra["command_sweep"] = rows
        paths.append(_write_sweep(rows, out))
    sigma_used = [c.sigma_s for c in exp.commands(run.loop)]
    doc = {"experiment": {**dataclasses.asdict(exp), "aid": run.aid.aid if run.aid else 0.0,
                          "sigma_s_per_cpg": sigma_used},
           "metrics": metrics, **extra}  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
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
    from ._plot import new_figure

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
    seconds it took (about 1-2 minutes the first time on a machine, about a second once cached)."""
    import gymnasium as gym

    import nms_gym

    from .bg import BGCircuit, BGParams
    from .body import Gait2de, simulate
    from .loop import ClosedLoop
    from .neural import CPGParams, simulate_cpg

    t0 = time.perf_counter()

    def part(name: str) -> None:
        log(f"  {name:<34} ready at {time.perf_counter() - t0:6.1f} s")

    for model in (Gait2de(), Gait2de(fixed_trunk=(0.0, 1.0, 0.0))):
        x = model.initial_state()
        model.dynamics(x, np.zeros(16))
        model.dynamics(np.stack([x, x]), np.zeros((2, 16)))
        model.lce_jacobian_diagonal(x, np.zeros(16))
        for method in ("ros2", "rk4"):
            simulate(model, x, lambda t: np.zeros(16), 0.01, method=method)
    part("body (gait2de, simulate)")
    simulate_cpg(CPGParams(), t_end=0.01)
    ClosedLoop().simulate(0.01)
    part("CPG, closed loop")
    from .walking import WalkExperiment, simulate_walk

    simulate_walk(WalkExperiment(duration_s=0.01))
    part("walking network (free body)")
    for env_id in nms_gym.ENV_VARIANTS:
        with warnings.catch_warnings():  # (Gymnasium's "out of date" notice for the v0 ids: not news here)
            warnings.simplefilter("ignore", DeprecationWarning)
            env = gym.make(env_id)
        env.reset(seed=0)
        env.step(env.action_space.sample())
        venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=2)
        venv.reset(seed=0)
        for _ in range(3):
            venv.step(venv.action_space.sample())
        part(env_id)
    circuit = BGCircuit(BGParams(), n_envs=1)
    circuit.reset(seed=0)
    circuit.step(np.full((1, BGParams().n_channels), 10.0))
    part("basal ganglia")
    return time.perf_counter() - t0


def cmd_warmup(args: argparse.Namespace) -> int:
    log = (lambda _msg: None) if args.quiet else print
    log("nms-gym warmup: compiling the kernels (about 1-2 minutes once per machine; then cached)")
    wall = warm_up(log)
    print(f"nms-gym warmup: kernels ready in {wall:.1f} s")
    return 0


def cmd_bg(args: argparse.Namespace) -> int:
    from .bg import run_bg_experiment

    t0 = time.perf_counter()
    result = run_bg_experiment(args.out)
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
        from ._plot import new_figure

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
    try:
        return args.func(args)
    except ValueError as exc:
        print(f"nms-gym: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
