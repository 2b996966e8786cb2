"""Which part of the equilibrium aid does the walker need? The walking network (nms_gym/loop/walk.toml) for 30 s
with its full aid, with one part of the aid removed at a time (pitch stabiliser, harness spring, horizontal
guidance), and at aid levels 1 .. 0. Prints walked time, the fall reason and the aid's work per stride.
Run: .venv/bin/python research/walk/ablation.py [duration_s]"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
from pathlib import Path

from nms_gym.loop import LoopConfig
from nms_gym.studies.walking import WalkExperiment, simulate_walk, walk_metrics, walks


def _with_aid(**changes: float) -> str:
    """A copy of walk.toml whose [aid] has ``changes`` (written to a temporary file; returns its path)."""
    text = (Path(__file__).resolve().parents[2] / "nms_gym" / "loop" / "walk.toml").read_text()
    head, rest = text.split("[aid]", 1)
    lines = [f"{k} = {v}" for k, v in changes.items()]
    keep = [ln for ln in rest.splitlines() if ln.split("=")[0].strip() not in changes]
    path = Path(tempfile.mkdtemp()) / "walk_ablation.toml"
    path.write_text(head + "[aid]\n" + "\n".join(lines + keep) + "\n")
    LoopConfig.from_toml(path)  # (validates)
    return str(path)


def main() -> None:
    dur = float(sys.argv[1]) if len(sys.argv) > 1 else 30.0
    cases = [
        ("full aid (level 1)", "walk", None),
        ("no pitch stabiliser", _with_aid(pitch_stiffness=0.0, pitch_damping=0.0), None),
        ("no harness spring", _with_aid(height_stiffness=0.0, height_damping=0.0), None),
        ("no horizontal guidance", _with_aid(guide_damping=0.0), None),
        ("pitch stabiliser halved", _with_aid(pitch_stiffness=500.0, pitch_damping=90.0), None),
        ("pitch stabiliser: stiffness only", _with_aid(pitch_damping=0.0), None),
        ("pitch stabiliser: damping only", _with_aid(pitch_stiffness=0.0), None),
        ("guidance halved", _with_aid(guide_damping=75.0), None),
        ("guidance doubled", _with_aid(guide_damping=300.0), None),
    ] + [(f"guidance speed {v:g} m/s", _with_aid(guide_speed=v), None) for v in (0.8, 1.0, 1.05, 1.15, 1.2, 1.3, 1.5)]
    cases += [(f"aid level {a:g}", "walk", a) for a in (0.9, 0.8, 0.6, 0.5, 0.4, 0.2, 0.0)]
    print(f"| aid ({dur:g} s) | walked (s) | fell | walks | strides | speed (m/s) | mean hip height (m) | aid work / "
          f"stride (J) | positive work / stride (J) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for name, net, level in cases:
        run = simulate_walk(dataclasses.replace(WalkExperiment(network=net, duration_s=dur), aid=level))
        m = walk_metrics(run)
        hip = float(run.x[run.t >= 5.0, 1].mean()) if run.t[-1] > 5.0 else float("nan")
        print(
            f"| {name} | {run.walked_s:.2f} | {run.fall_reason or 'no'} | {'yes' if walks(run, m) else 'no'} | "
            f"{m['n_strides']:.0f} | {m['speed_m_s']:.3f} | {hip:.3f} | {m['aid_work_j_per_stride']:.1f} | "
            f"{m['aid_positive_work_j_per_stride']:.1f} |"
        )


if __name__ == "__main__":
    main()
