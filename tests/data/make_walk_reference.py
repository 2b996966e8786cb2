"""Write nms_gym/gait_reference.toml: result21's mean joint curves over the gait cycle (the `corr_*` reference of
`nms-gym walk`), from tests/data/gait2de_walking_result21.npz. Run: .venv/bin/python tests/data/make_walk_reference.py
(tests/test_walking.py checks that the packaged file equals what this script computes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nms_gym.body import Gait2de
from nms_gym.gait import GaitRecording, reference_curves

ROOT = Path(__file__).resolve().parents[2]
R21_DUR, R21_SPEED, R21_NODES, R21_MASS, STRIDES = 0.642, 1.1, 400, 75.0, 5
N_POINTS = 101


def result21_recording() -> GaitRecording:
    """result21's step, mirrored into a stride and tiled 5 times (as tests/test_gait.py does)."""
    data = np.load(ROOT / "tests" / "data" / "gait2de_walking_result21.npz")["data"]
    x, u = data[:, :50], data[:, 50:66]
    grf = Gait2de().dynamics(x, u).grf
    q = x[:, :9]
    qm, gm = q.copy(), grf.copy()
    qm[:, 3:6], qm[:, 6:9] = q[:, 6:9], q[:, 3:6]
    gm[:, 0:3], gm[:, 3:6] = grf[:, 3:6], grf[:, 0:3]
    qm[:, 0] += R21_SPEED * R21_DUR
    sq, sg = np.concatenate([q, qm]), np.concatenate([grf, gm])
    Q = np.concatenate([sq + np.r_[2 * R21_SPEED * R21_DUR * k, np.zeros(8)] for k in range(STRIDES)])
    G = np.tile(sg, (STRIDES, 1))
    t = np.arange(Q.shape[0]) * (R21_DUR / R21_NODES)
    return GaitRecording.from_gait2de(t, Q, G, body_mass_kg=R21_MASS)


def curves() -> dict[str, np.ndarray]:
    return reference_curves(result21_recording(), n_points=N_POINTS)


def render(c: dict[str, np.ndarray]) -> str:
    lines = [
        "# result21's mean joint angles over the gait cycle (rad, gait2de signs: hip + flexion, knee flexion negative,",
        "# ankle + dorsiflexion), 0 .. 100 % from heel strike in 101 points: the reference of `corr_hip`, `corr_knee`,",
        "# `corr_ankle` in nms_gym.gait. Written by tests/data/make_walk_reference.py from the verified 400-node",
        "# gait2de walking solution result21 (csu-hmc/2DEKF, 1.1 m/s, stride 1.284 s) [literature].",
        f"n_points = {N_POINTS}",
    ]
    for k in ("hip", "knee", "ankle"):
        lines.append(f"{k} = [{', '.join(f'{v:.6f}' for v in c[k])}]")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    out = ROOT / "nms_gym" / "gait_reference.toml"
    out.write_text(render(curves()))
    print("wrote", out)
