"""The README's table of sigma_s steps on the v1 network (research script; run from the repository root).

    .venv/bin/python research/hip_swing_v1/check.py

For each faster -> slower step (60 s, step at 30 s): the peak-to-peak hip angle of the last cycle before the step,
the first complete cycle after it and the last cycle, and the number of hip-velocity sign changes per steady cycle
(2 = a single-loop orbit as in the paper's Fig. 9; more = extra loops). The metric of nms_gym.studies.paper counts a
"larger first swing" only if it exceeds both steady swings by more than 0.01 rad.
"""

import numpy as np

from nms_gym.loop import ClosedLoop, LoopConfig
from nms_gym.neural import MLRCommand
from nms_gym.signals import cycles

STEPS = [(12, 10), (10, 8), (10, 7), (10, 6), (11, 10), (11, 9), (12, 8), (12, 9), (13, 9), (14, 8), (14, 9)]
loop = ClosedLoop(LoopConfig.packaged("hip_swing_v1"))


def sign_changes(t, v, c):
    w = (t >= c[0]) & (t <= c[1])
    s = np.sign(v[w])
    return int(np.sum(s[1:] != s[:-1]))


def step(before, after, t_step=30.0, t_end=60.0):
    tr = loop.simulate(t_end, MLRCommand(sigma_s=before, sigma_s_steps=((t_step, after),)), sample_dt=0.005)
    t, hip, hd = tr.t, tr.joint("R_hip"), tr.joint_speed("R_hip")
    b = (t > t_step - 10) & (t < t_step)
    a = t > t_end - 10
    cb = [c for c in cycles(t, hip, level=hip[b].mean(), t_from=t_step - 10) if c[1] <= t_step]
    ca = cycles(t, hip, level=hip[a].mean(), t_from=t_step)

    def amp(c):
        return float(np.ptp(hip[(t >= c[0]) & (t <= c[1])]))

    return amp(cb[-1]), amp(ca[0]), amp(ca[-1]), sign_changes(t, hd, cb[-1]), sign_changes(t, hd, ca[-1])


if __name__ == "__main__":
    print("| sigma_s step | steady before | first after | steady after | first - max(steady) | sign changes b/a |")
    for before, after in STEPS:
        sb, first, sa, zb, za = step(before, after)
        print(f"| {before} -> {after} | {sb:.3f} | {first:.3f} | {sa:.3f} | {first - max(sb, sa):+.3f} | {zb} / {za} |")
