"""Quick look at a walking network: run it for a few seconds, print when/if it falls and how far it went."""

from __future__ import annotations

import sys
import time

import numpy as np

from nms_gym.loop import ClosedLoop, LoopConfig, LoopDiverged


def run(cfg: LoopConfig, t_end: float = 6.0) -> None:
    loop = ClosedLoop(cfg)
    t0 = time.perf_counter()
    try:
        tr = loop.simulate(t_end, sample_dt=0.01)
    except LoopDiverged as exc:
        print("diverged", exc)
        return
    wall = time.perf_counter() - t0
    y = tr.y[:, 1]
    x = tr.y[:, 0]
    fall = np.flatnonzero(y < 0.7)
    tf = tr.t[fall[0]] if fall.size else None
    print(f"wall {wall:.2f}s for {t_end}s; fall at {tf}; x_end {x[-1]:.2f} m; y min {y.min():.3f}")
    for name in ("R_hip", "L_hip", "R_knee", "R_ankle"):
        q = tr.joint(name)
        print(f"  {name}: {q.min():+.2f} .. {q.max():+.2f}")
    k = slice(0, None, 25)
    print("  t    ", np.round(tr.t[k], 2))
    print("  y    ", np.round(y[k], 2))
    print("  x    ", np.round(x[k], 2))
    print("  Rhip ", np.round(tr.joint("R_hip")[k], 2))
    print("  Lhip ", np.round(tr.joint("L_hip")[k], 2))


if __name__ == "__main__":
    cfg = LoopConfig.packaged("walk") if len(sys.argv) < 2 else LoopConfig.from_toml(sys.argv[1])
    run(cfg, float(sys.argv[2]) if len(sys.argv) > 2 else 6.0)
