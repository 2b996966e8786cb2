"""ROS2-F accuracy on the CPG walker's own trajectory (issue 14 item 1: "and on walking trajectories of your own"):
the walking network (nms_gym/loop/walk.toml, aid 1) integrated at substeps of 2, 1 and 0.5 ms against a fine
reference at 0.02 ms (its convergence checked against 0.04 ms): the largest joint-angle deviation over the first
0.3 s and 1 s. Run: .venv/bin/python research/walk/accuracy.py"""

from __future__ import annotations

import dataclasses

import numpy as np

from nms_gym.loop import ClosedLoop, LoopConfig


def run(h: float, t_end: float) -> np.ndarray:
    cfg = dataclasses.replace(LoopConfig.packaged("walk"), substep=h)
    tr = ClosedLoop(cfg).simulate(t_end, sample_dt=0.01)
    return tr.t, tr.y[:, 3:9]


def main() -> None:
    t_end = 1.0
    t, ref = run(2e-5, t_end)
    _, ref2 = run(4e-5, t_end)
    print(f"reference 0.02 ms vs 0.04 ms: {np.abs(ref2 - ref).max():.2e} rad over {t_end} s")
    for h in (0.002, 0.001, 0.0005):
        _, q = run(h, t_end)
        d = np.abs(q - ref)
        print(
            f"substep {h * 1e3:g} ms: max joint-angle deviation {d[t <= 0.3 + 1e-9].max():.4f} rad over 0.3 s, "
            f"{d.max():.4f} rad over {t_end} s"
        )


if __name__ == "__main__":
    main()
