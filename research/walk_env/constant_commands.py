"""The best constant command on nms_gym/Walk-v0: a grid of constant actions (i_inj 0; σs, α_MLR, θ_MLR), each
run for 60 s (3000 steps) at several aid levels in one native vector env; the lowest aid at which any constant
walks 60 s, and the returns the agents are compared with.

    .venv/bin/python research/walk_env/constant_commands.py [--aids 0.35 0.3 0.25] [--out constant.json]
"""

from __future__ import annotations

import argparse
import itertools
import json

import gymnasium as gym
import numpy as np

import nms_gym  # noqa: F401

SIGMA = np.linspace(-0.75, -0.25, 6)  # σs 8.4 .. 13.4 (the walker's 10.76 is -0.499)
ALPHA = np.linspace(-0.2, 0.2, 5)  # α_MLR 0.8 .. 1.2
THETA = np.linspace(-0.25, 0.25, 5)  # θ_MLR -1 .. 1
STEPS = 3000


def run(aid: float, actions: np.ndarray, steps: int = STEPS) -> dict:
    n = actions.shape[0]
    venv = gym.make_vec("nms_gym/Walk-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        max_episode_steps=steps, aid=aid)  # fmt: skip
    venv.reset(seed=0)
    alive = np.ones(n, dtype=bool)
    ret = np.zeros(n)
    length = np.zeros(n, dtype=int)
    speed = np.full(n, np.nan)
    reason = [""] * n
    for _ in range(steps):
        a = actions.copy()
        a[~alive] = 0.0
        _, r, term, trunc, info = venv.step(a.astype(np.float32))
        ret[alive] += r[alive]
        length[alive] += 1
        ended = alive & (term | trunc)
        for i in np.flatnonzero(ended):
            speed[i] = info["clinical_speed_m_s"][i]
            reason[i] = str(info["termination"][i]) if term[i] else "time_limit"
        alive &= ~ended
        if not alive.any():  # (an ended row autoresets and runs on: ignored from its end)
            break
    return {"return": ret, "length": length, "speed": speed, "reason": reason}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--aids", type=float, nargs="*", default=[0.35, 0.3, 0.25])
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    grid = np.array([[0.0, s, al, th] for s, al, th in itertools.product(SIGMA, ALPHA, THETA)])
    out = {"grid": grid.tolist(), "aids": {}}
    for aid in args.aids:
        r = run(aid, grid)
        walked = r["length"] >= STEPS
        best = int(np.argmax(r["return"]))
        print(f"aid {aid:.2f}: {int(walked.sum())}/{len(grid)} constants walk 60 s; best return "
              f"{r['return'][best]:.1f} (action {grid[best].round(3).tolist()}, {r['length'][best] * 0.02:.1f} s, "
              f"speed {r['speed'][best]:.3f})")  # fmt: skip
        out["aids"][str(aid)] = {"walked": int(walked.sum()), "best_action": grid[best].tolist(),
                                 "best_return": float(r["return"][best]),
                                 "best_length_s": float(r["length"][best] * 0.02),
                                 "lengths_s": (r["length"] * 0.02).tolist(), "returns": r["return"].tolist(),
                                 "reasons": r["reason"]}  # fmt: skip
    if args.out:
        with open(args.out, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
