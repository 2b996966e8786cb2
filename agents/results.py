"""Aggregate run bundles into the README results table and learning curves.

    python agents/results.py runs --out docs/results

Reads ``runs/<algo>/<env>/seed*/evaluation.json`` (and ``evaluations.npz``); writes ``results.md``,
``results.json`` and ``learning_curves.png`` into ``--out``. Agents: mean ± sd over seeds of each seed's
evaluation mean; baselines: mean ± sd over the evaluation episodes (they do not depend on the training seed).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

COLUMNS = (
    ("return", "task return", "{:.0f}"),
    ("period_error", "period error", "{:.3f}"),
    ("amplitude_error", "amplitude error", "{:.3f}"),
    ("effort", "effort (mean u²)", "{:.3f}"),
    ("clinical_swing_period_s", "swing period (s)", "{:.3f}"),
    ("clinical_hip_rom_rad", "hip ROM (rad)", "{:.3f}"),
    ("clinical_cycle_time_cv", "cycle-time CV", "{:.3f}"),
    ("clinical_tremor_band_power", "4–6 Hz power frac.", "{:.4f}"),
)
DBS_COLUMNS = (
    ("return", "task return", "{:.0f}"),
    ("clinical_beta_rms", "electrode beta RMS (spikes/s)", "{:.2f}"),
    ("clinical_stimulation_energy", "stimulation energy (130 Hz, amplitude 1 = 1)", "{:.3f}"),
    ("clinical_dbs_amplitude", "mean amplitude", "{:.3f}"),
    ("clinical_dbs_frequency_hz", "mean frequency (Hz)", "{:.1f}"),
    ("clinical_hip_rom_rad", "hip ROM (rad)", "{:.3f}"),
    ("clinical_cycle_time_cv", "cycle-time CV", "{:.3f}"),
)


def columns(env: str) -> tuple[tuple[str, str, str], ...]:
    """The table's columns for an env id's family."""
    return DBS_COLUMNS if env.startswith("DBS") else COLUMNS


def _baselines(rows: dict) -> list[str]:
    return [k for k in rows if k.endswith("_baseline")]


def collect(root: Path) -> dict:
    table: dict = {}
    for ev in sorted(root.glob("*/*/seed*/evaluation.json")):
        algo, env = ev.parts[-4], ev.parts[-3]
        data = json.loads(ev.read_text())
        entry = table.setdefault(env, {}).setdefault(algo, {"seeds": [], "wall_s": [], "curves": []})
        entry["seeds"].append(data["agent"]["mean"])
        entry["wall_s"].append(data.get("training_wall_s") or float("nan"))
        npz = ev.parent / "evaluations.npz"
        if npz.exists():
            d = np.load(npz)
            entry["curves"].append((d["timesteps"].tolist(), d["results"].mean(1).tolist()))
        for base in _baselines(data):
            table[env].setdefault(base, {"mean": data[base]["mean"], "sd": data[base]["sd"]})
        cfg = json.loads((ev.parent / "config.json").read_text())
        entry["total_timesteps"] = cfg["total_timesteps"]
        entry["algo"] = cfg["algo"]
    return table


def fmt(mean: float, sd: float, f: str) -> str:
    """``mean ± sd``; "–" where the metric is undefined (NaN: e.g. the pulse frequency when nothing was delivered)."""
    if mean is None or not np.isfinite(mean):
        return "–"
    return f"{f.format(mean)} ± {f.format(sd)}"


def markdown(table: dict) -> str:
    """One table per env family (hip swing, DBS), each with its columns."""
    blocks = []
    for family in sorted({columns(env) for env in table}, key=lambda c: c is DBS_COLUMNS):
        envs = [env for env in table if columns(env) is family]
        blocks.append(_markdown(table, envs, family))
    return "\n\n".join(blocks)


def _markdown(table: dict, envs: list[str], cols: tuple) -> str:
    head = "| env | controller | " + " | ".join(c[1] for c in cols) + " |"
    lines = [head, "|---|---|" + "---|" * len(cols)]
    for env in envs:
        rows = table[env]
        bases = _baselines(rows)
        agents = sorted(k for k in rows if k not in bases)
        for name in (*bases, *agents):
            r = rows[name]
            if "seeds" in r:
                vals = {k: [s[k] for s in r["seeds"]] for k, _, _ in cols}
                cells = [fmt(np.nanmean(vals[k]), np.nanstd(vals[k]), f) for k, _, f in cols]
                minutes = np.nanmean(r["wall_s"]) / 60
                label = f"{r['algo']} ({len(r['seeds'])} seeds, {r['total_timesteps']:,} steps, {minutes:.1f} min)"
            else:
                cells = [fmt(r["mean"][k], r["sd"][k], f) for k, _, f in cols]
                label = name.replace("_", " ")
            lines.append(f"| {env} | {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(table: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = list(table)
    fig, axs = plt.subplots(1, len(envs), figsize=(4 * len(envs), 3.2), squeeze=False, sharey=False)
    for ax, env in zip(axs[0], envs, strict=True):
        bases = _baselines(table[env])
        agents = sorted(k for k in table[env] if k not in bases)
        for name, color in zip(agents, ("tab:red", "tab:blue", "tab:green", "tab:purple"), strict=False):
            curves = table[env][name]["curves"]
            label = f"{table[env][name]['algo']} {table[env][name]['total_timesteps'] // 1000}k"
            if curves:
                steps = np.array(curves[0][0]) / 1000.0
                ys = np.array([c[1] for c in curves if len(c[1]) == len(steps)])
                ax.plot(steps, ys.mean(0), color=color, label=f"{label} (mean of {len(ys)} seeds)")
                ax.fill_between(steps, ys.mean(0) - ys.std(0), ys.mean(0) + ys.std(0), color=color, alpha=0.2)
        for base, ls in zip(bases, ("--", ":", "-."), strict=False):
            if base != "random_baseline":
                ax.axhline(table[env][base]["mean"]["return"], color="k", ls=ls, lw=1, label=base.replace("_", " "))
        ax.set_title(env, fontsize=9)
        ax.set_xlabel("environment steps (thousands)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, frameon=False, loc="lower right")
    axs[0][0].set_ylabel("evaluation return (periodic eval)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", help="directory holding <algo>/<env>/seed*/ bundles")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    table = collect(Path(args.runs))
    if not table:
        print(f"no run bundles under {args.runs}", file=sys.stderr)
        return 1
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    md = markdown(table)
    (out / "results.md").write_text(md + "\n")
    (out / "results.json").write_text(json.dumps(table, indent=1))
    plot(table, out / "learning_curves.png")
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
