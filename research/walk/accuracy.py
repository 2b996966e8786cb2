"""ROS2-F accuracy on the CPG walker's own trajectory (issue 14 item 1: "and on walking trajectories of your own"):
the walking network (nms_gym/loop/walk.toml, aid 1) from result21's first node, integrated at substeps of 2, 1, 0.5
and 0.25 ms against a fine reference at 0.02 ms (its convergence checked against 0.04 ms): the largest joint-angle
deviation over the first 0.3 s, and in each second of 5 s. Run: .venv/bin/python research/walk/accuracy.py
(about a minute)."""

from __future__ import annotations

import dataclasses

import numpy as np

from nms_gym.loop import ClosedLoop, LoopConfig

T_END = 5.0  # s


def run(h: float) -> tuple[np.ndarray, np.ndarray]:
    cfg = dataclasses.replace(LoopConfig.packaged("walk"), substep=h)
    tr = ClosedLoop(cfg).simulate(T_END, sample_dt=0.01)
    return tr.t, tr.y[:, 3:9]


def main() -> None:
    t, ref = run(2e-5)
    _, ref2 = run(4e-5)
    judge = t <= 0.3 + 1e-9
    print(f"reference 0.02 ms vs 0.04 ms: {np.abs(ref2 - ref)[judge].max():.1e} rad over 0.3 s, "
          f"{np.abs(ref2 - ref).max():.1e} over {T_END:g} s")  # fmt: skip
    for h in (0.002, 0.001, 0.0005, 0.00025):
        _, q = run(h)
        d = np.abs(q - ref).max(axis=1)
        per_s = [d[(t > k - 1e-9) & (t <= k + 1.0 + 1e-9)].max() for k in range(int(T_END))]
        print(f"substep {h * 1e3:g} ms: max joint-angle deviation {d[judge].max():.2g} rad over 0.3 s; per second "
              f"of {T_END:g} s: " + ", ".join(f"{v:.2g}" for v in per_s))  # fmt: skip


if __name__ == "__main__":
    main()
