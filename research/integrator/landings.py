"""Hard landings at the default 1 ms step: how many of 60 stay finite (the secant-friction W against the CE-only W).

The free body starts 15 cm above one of result21's postures (nodes 0, 100, 200, 300), at a forward speed of 0.5, 1 or
1.5 m/s and a downward speed of 1.5 .. 5.5 m/s, every muscle at excitation and activation 0.1, and falls onto its feet
for 0.4 s. A run counts as finite if ``simulate`` neither diverges nor leaves the model's domain. Measured 2026-12-15
(README "Walking", the "Accurate contact integration" item; nms_gym/body/integrate.py): ROS2-F with the friction's
secant damping 51/60 (failures at 3.5 / 4.5 / 5.5 m/s: 3 / 3 / 3), the CE-only W 25/60 (2 / 3 / 8 / 10 / 12 from 1.5
m/s); ROS2-F with the friction's slope (the scheme before, commit f2ce97f: check out its nms_gym/body/physics.py to
reproduce) 35/60 (1 / 3 / 9 / 12 from 2.5 m/s). Run: ``.venv/bin/python research/integrator/landings.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
from conftest import read_reference

from nms_gym.body import Gait2de
from nms_gym.body.integrate import SimulationDiverged, simulate

DOWN_SPEEDS = (1.5, 2.5, 3.5, 4.5, 5.5)  # m/s


def main() -> None:
    _, data, _ = read_reference("gait2de_walking_result21")
    model = Gait2de()
    for method in ("ros2", "ros2-ce"):
        fails: list[float] = []
        total = 0
        for node in (0, 100, 200, 300):
            for vx in (0.5, 1.0, 1.5):
                for vy in DOWN_SPEEDS:
                    x = data[node, :50].copy()
                    x[1] += 0.15
                    x[9], x[10] = vx, -vy
                    x[34:50] = 0.1
                    total += 1
                    try:
                        simulate(model, x, lambda t: np.full(16, 0.1), 0.4, 0.01, dt=0.001, method=method)
                    except (SimulationDiverged, ValueError):
                        fails.append(vy)
        by_speed = {v: fails.count(v) for v in DOWN_SPEEDS}
        print(f"{method}: finite {total - len(fails)}/{total} at 1 ms; failures by downward speed (m/s): {by_speed}")


if __name__ == "__main__":
    main()
