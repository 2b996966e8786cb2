"""Write tests/data/render_reference.npz: frames of the 0.3 numpy rasteriser (the reference the Pillow renderer is
compared against, within a pixel tolerance, in tests/test_render.py). Run once; it pins the pictures, not the code.

    .venv/bin/python tests/data/make_render_reference.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))


def cases() -> dict[str, tuple[dict, np.ndarray, np.ndarray]]:
    """name -> (renderer kwargs, stick (20,), activations (16,))."""
    from nms_gym.render import STANDING_STICK

    def flex(stick: np.ndarray, angle: float) -> np.ndarray:
        p = np.array(stick, dtype=float).reshape(10, 2)
        c, s = np.cos(angle), np.sin(angle)
        p[2:6] = (p[2:6] - p[1]) @ np.array([[c, -s], [s, c]]).T + p[1]
        return p.ravel()

    rng = np.random.default_rng(7)
    walk = flex(STANDING_STICK, 0.45)
    walk[0::2] += 3.1
    return {
        "standing": ({}, STANDING_STICK.copy(), np.zeros(16)),
        "flexed_active": ({}, flex(STANDING_STICK, 0.5), rng.random(16)),
        "follow_walk": ({"follow": True}, walk, rng.random(16)),
        "small_wide": ({"width": 320, "height": 200}, flex(STANDING_STICK, -0.3), np.ones(16)),
    }


def main() -> None:
    from nms_gym.render import StickFigureRenderer

    out = {}
    for name, (kw, stick, act) in cases().items():
        out[name] = StickFigureRenderer(**kw).render(stick, act)
    np.savez_compressed(HERE / "render_reference.npz", **out)
    print("wrote", HERE / "render_reference.npz", {k: v.shape for k, v in out.items()})


if __name__ == "__main__":
    main()
