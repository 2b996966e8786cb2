"""A trained Walk-v0 controller over a long episode: is its walk stationary?

    .venv/bin/python research/walk_env/long_run.py runs/walk3m/ppo_walk/seed0 --aid 0 --seconds 600 [--seed 20000]

Runs the bundle's deterministic policy for one episode of ``--seconds`` at ``--aid`` (joint noise ``--noise`` rad at
reset), then measures the episode trace (``WalkTask.trace``) per minute with ``nms_gym.tasks.walk.walk_trace_metrics``:
speed, stride length and time, cadence, hip ROM; ``stationarity_pct`` is the largest relative change of speed,
stride length and hip ROM between the second minute and the last minute (issue 23's measure).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "agents"))
from _common import load_policy

import nms_gym  # noqa: F401
from nms_gym.tasks.walk import walk_trace_metrics

KEYS = ("speed_m_s", "stride_length_m", "stride_time_s", "cadence_steps_min", "hip_rom_deg", "stride_time_cv_pct")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("bundle", type=Path)
    ap.add_argument("--aid", type=float, default=0.0)
    ap.add_argument("--seconds", type=float, default=600.0)
    ap.add_argument("--seed", type=int, default=20_000)
    ap.add_argument("--noise", type=float, default=0.02)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    cfg, policy = load_policy(args.bundle)
    steps = round(args.seconds / 0.02)
    kw = {**cfg.env_kwargs, "aid": args.aid, "initial_noise": args.noise}
    env = gym.make(cfg.env_id, max_episode_steps=steps, episode_steps=steps, **kw)
    obs, _ = env.reset(seed=args.seed)
    done = 0
    for _ in range(steps):
        obs, _, term, trunc, info = env.step(policy(obs[None, :])[0])
        done += 1
        if term or trunc:
            break
    task = env.unwrapped.engine.task
    trace = task.trace(0, done)
    bp = task.loop.body.params
    out = {"bundle": str(args.bundle), "aid": args.aid, "seconds": args.seconds, "seed": args.seed,
           "walked_s": done * 0.02, "termination": info.get("termination", "time_limit"), "minutes": []}  # fmt: skip
    per_min = round(60.0 / 0.02)
    for m in range(done // per_min):
        seg = trace[m * per_min : (m + 1) * per_min + 1]
        met = walk_trace_metrics(seg, 0.02, 0.0, bp.body_mass, bp.body_weight)
        out["minutes"].append({key: met[key] for key in KEYS})
    mins = out["minutes"]
    if len(mins) >= 3:
        second, last = mins[1], mins[-1]
        out["stationarity_pct"] = max(100.0 * abs(last[key] - second[key]) / abs(second[key])
                                      for key in ("speed_m_s", "stride_length_m", "hip_rom_deg"))  # fmt: skip
    print(json.dumps(out, indent=1))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
