"""Benchmark of the walking loop (issue 14 item 9): six CPGs + the free gait2de body with ground contact and the
equilibrium aid (nms_gym/loop/walk.toml), against Gymnasium's Walker2d-v5 measured in the same run.

1. one walker, one core: simulated seconds per wall second of ``ClosedLoop.advance`` in 20 ms control steps (the
   raw loop) and of ``nms_gym.studies.walking.simulate_walk`` (its 5 ms recording and fall checks) [target >= 100x];
2. native batching: control steps (20 ms = 20 ROS2-F substeps) per second at N = 1, 64, 1024 walkers (one
   ``advance`` call for all; from N = 128 on its row ranges run in one thread per core) [target >= 10,000 per core
   at N = 1024], and N = 1024 on one thread [target: >= 1.7x from one core to two];
2b. ``nms_gym/Walk-v0``: the single env (``gym.make``, the neutral command with small noise, resets included) and
   with ``upper_controller="bg"``; the native vector env at N = 64 and 1024, on every core and on one, and with the
   basal ganglia [target <= 30 % extra]; its real-time factor against Walker2d-v5's [target >= 1.5x];
3. Walker2d-v5 (MuJoCo) single env: steps/s and real-time factor, in the same run (skipped without mujoco);
4. MyoSuite's myoLegWalk-v0 (80 muscles, MuJoCo) single env, in the same run: MyoSuite 3.0 requires gymnasium < 1.3
   and nms_gym's environment has a newer Gymnasium, so it runs in a child process of its own interpreter
   (``--myosuite-python``, default ``.venv-myosuite/bin/python``, made by ``make venv-myosuite``; skipped if absent).
Walker2d-v5 and myoLegWalk-v0 take uniform random actions drawn before the clock starts, after 200 warm-up steps,
and are reset when an episode ends; real-time factor = steps/s × their dt.

Run: ``.venv/bin/python benchmarks/bench_walk.py [--quick] [--json PATH]``. The walkers are started from the
network's initial state and run open-ended (a batch keeps stepping rows that fell: the cost of a step does not
depend on it).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
from pathlib import Path

import numpy as np
from _common import loadavg, machine_info, verdict

from nms_gym.loop import ClosedLoop, LoopConfig
from nms_gym.loop.modifiers import LoopModifiers
from nms_gym.studies.walking import WalkExperiment, simulate_walk

CONTROL_DT = 0.02  # s, one control step (the envs' default)
TARGET_RTF = 100.0  # one walker, one core [issue 14 item 9]
TARGET_BATCH = 10_000.0  # control steps per second per core at N = 1024 [issue 14 item 9]


def bench_loop(n: int, seconds: float, threads: int | None = None) -> dict:
    loop = ClosedLoop(LoopConfig.packaged("walk"))
    if threads is not None:
        loop.threads = threads
    nsub = round(CONTROL_DT / loop.h)
    st = loop.initial_state(n)
    cmd = loop.command_buffer(n)
    mods = LoopModifiers.neutral(n)
    loop.advance(st, cmd, mods, nsub)  # compile / warm
    steps = max(5, round(seconds / CONTROL_DT))
    t0 = time.perf_counter()
    for _ in range(steps):
        loop.advance(st, cmd, mods, nsub)
    wall = time.perf_counter() - t0
    return {"n": n, "threads": loop.threads if n >= 128 else 1, "control_steps": steps, "wall_s": wall,
            "control_steps_per_s": n * steps / wall,
            "rtf_per_walker": steps * CONTROL_DT / wall, "failed_rows": int(np.count_nonzero(st.status))}  # fmt: skip


def bench_simulate_walk(seconds: float) -> dict:
    simulate_walk(WalkExperiment(duration_s=0.1))
    t0 = time.perf_counter()
    run = simulate_walk(WalkExperiment(duration_s=seconds))
    wall = time.perf_counter() - t0
    return {"simulated_s": run.walked_s, "wall_s": wall, "rtf": run.walked_s / wall, "fell": run.fell}


def bench_walk_env(steps: int, **kwargs) -> dict:
    """``nms_gym/Walk-v0`` single env (``gym.make``: TimeLimit, checkers' wrappers and all), the neutral command with
    small noise (it keeps walking), reset when an episode ends."""
    import gymnasium as gym

    import nms_gym  # noqa: F401

    env = gym.make("nms_gym/Walk-v0", **kwargs)
    env.reset(seed=0)
    n_act = env.action_space.shape[0]
    base = np.zeros(n_act, dtype=np.float32)
    if n_act == 4:
        base[1::4] = -0.4989  # sigma_s 10.76 in every group: the walker's neutral command
    acts = (base + np.random.default_rng(0).normal(0.0, 0.02, (steps + 50, n_act))).astype(np.float32)
    for a in acts[:50]:
        if any(env.step(a)[2:4]):
            env.reset()
    t0 = time.perf_counter()
    for a in acts[50:]:
        if any(env.step(a)[2:4]):
            env.reset()
    wall = time.perf_counter() - t0
    return {"kwargs": kwargs, "steps_per_s": steps / wall, "rtf": steps / wall * CONTROL_DT}


def bench_walk_vector(n: int, steps: int, threads: int | None = None, **kwargs) -> dict:
    """``nms_gym/Walk-v0``'s native vector env: env-steps per second at ``n`` sub-envs (the neutral command), on
    ``threads`` threads (None: every core)."""
    import gymnasium as gym

    import nms_gym  # noqa: F401

    venv = gym.make_vec("nms_gym/Walk-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    if threads is not None:
        venv.unwrapped.engine.loop.threads = threads
    venv.reset(seed=0)
    a = np.zeros((n, venv.single_action_space.shape[0]), dtype=np.float32)  # (the BG's: the tonic cortical drive)
    if a.shape[1] == 4:
        a[:, 1] = -0.4989
    venv.step(a)
    t0 = time.perf_counter()
    for _ in range(steps):
        venv.step(a)
    wall = time.perf_counter() - t0
    return {"n": n, "threads": venv.unwrapped.engine.loop.threads, "kwargs": kwargs,
            "env_steps_per_s": n * steps / wall}


def bench_walker2d(steps: int) -> dict | None:
    try:
        import gymnasium as gym
        import mujoco
    except ImportError:
        return None
    env = gym.make("Walker2d-v5")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (steps, *env.action_space.shape)).astype(np.float32)
    for a in acts[:200]:
        if any(env.step(a)[2:4]):
            env.reset()
    t0 = time.perf_counter()
    for a in acts:
        if any(env.step(a)[2:4]):
            env.reset()
    wall = time.perf_counter() - t0
    dt = float(env.unwrapped.dt)
    return {"mujoco": mujoco.__version__, "steps_per_s": steps / wall, "dt_s": dt, "rtf": steps / wall * dt}


MYOSUITE_CHILD = r"""
import json, sys, time
import numpy as np
import myosuite
from myosuite.utils import gym
steps = int(sys.argv[1])
env = gym.make("myoLegWalk-v0")
env.reset(seed=0)
lo, hi = env.action_space.low, env.action_space.high
acts = np.random.default_rng(0).uniform(lo, hi, (steps + 200, *env.action_space.shape)).astype(np.float32)
for a in acts[:200]:
    if any(env.step(a)[2:4]):
        env.reset()
t0 = time.perf_counter()
for a in acts[200:]:
    if any(env.step(a)[2:4]):
        env.reset()
wall = time.perf_counter() - t0
import mujoco
dt = float(env.unwrapped.dt)
print(json.dumps({"myosuite": myosuite.__version__, "mujoco": mujoco.__version__, "steps_per_s": steps / wall,
                  "dt_s": dt, "rtf": steps / wall * dt, "n_actions": int(env.action_space.shape[0])}))
"""


def bench_myosuite(python: str, steps: int) -> dict | None:
    """myoLegWalk-v0 in a child process of ``python`` (an interpreter with MyoSuite installed); None if absent."""
    if not Path(python).exists():
        return None
    out = subprocess.run([python, "-c", MYOSUITE_CHILD, str(steps)], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", default=None)
    ap.add_argument("--myosuite-python", default=".venv-myosuite/bin/python",
                    help="an interpreter with MyoSuite installed (make venv-myosuite)")
    args = ap.parse_args()
    q = args.quick
    R: dict = {"machine": machine_info(), "loadavg_start": loadavg()}
    R["one_walker_loop"] = bench_loop(1, 10.0 if q else 30.0)
    R["one_walker_simulate_walk"] = bench_simulate_walk(10.0 if q else 30.0)
    R["batched"] = [bench_loop(n, s) for n, s in ((1, 5.0), (64, 1.0 if q else 2.0), (1024, 0.2 if q else 0.5))]
    R["batched_one_thread"] = bench_loop(1024, 0.2 if q else 0.5, threads=1)
    R["walk_env"] = bench_walk_env(2000 if q else 10000)
    R["walk_env_bg"] = bench_walk_env(1000 if q else 5000, upper_controller="bg")
    R["walk_vector"] = [bench_walk_vector(n, s) for n, s in ((64, 50 if q else 200), (1024, 10 if q else 30))]
    R["walk_vector"].append(bench_walk_vector(1024, 10 if q else 30, threads=1))
    R["walk_vector_bg"] = bench_walk_vector(1024, 10 if q else 30, upper_controller="bg")
    R["walker2d"] = bench_walker2d(5000 if q else 20000)
    R["myolegwalk"] = bench_myosuite(args.myosuite_python, 500 if q else 3000)
    R["loadavg_end"] = loadavg()
    one = R["one_walker_loop"]
    big = R["batched"][-1]
    print(
        f"one walker, raw loop:       {one['rtf_per_walker']:.0f}x real time   [target >= {TARGET_RTF:.0f}x: "
        f"{verdict(one['rtf_per_walker'] >= TARGET_RTF)}]"
    )
    w = R["one_walker_simulate_walk"]
    print(f"one walker, simulate_walk:  {w['rtf']:.0f}x real time (5 ms recording + fall checks)")
    for b in R["batched"]:
        print(f"N = {b['n']:5d}: {b['control_steps_per_s']:9.0f} control steps/s ({b['rtf_per_walker']:.1f}x real "
              f"time per walker)")  # fmt: skip
    print(
        f"N = 1024 target >= {TARGET_BATCH:.0f} control steps/s: {verdict(big['control_steps_per_s'] >= TARGET_BATCH)}"
    )
    one_t = R["batched_one_thread"]
    ratio = big["control_steps_per_s"] / one_t["control_steps_per_s"]
    print(f"N = 1024 on {big['threads']} threads / on 1: {ratio:.2f}x ({one_t['control_steps_per_s']:.0f} control "
          "steps/s on 1) [target >= 1.7x from one core to two]")
    we = R["walk_env"]
    print(f"nms_gym/Walk-v0 single env: {we['steps_per_s']:.0f} steps/s, {we['rtf']:.0f}x real time; with "
          f"upper_controller='bg': {R['walk_env_bg']['steps_per_s']:.0f} steps/s "
          f"({100 * (we['steps_per_s'] / R['walk_env_bg']['steps_per_s'] - 1):.0f} % more time per step)")  # fmt: skip
    for b in R["walk_vector"]:
        print(f"nms_gym/Walk-v0 native vector env, N = {b['n']:5d}, {b['threads']} thread(s): "
              f"{b['env_steps_per_s']:9.0f} env-steps/s")  # fmt: skip
    vb = R["walk_vector_bg"]
    extra = 100 * (R["walk_vector"][1]["env_steps_per_s"] / vb["env_steps_per_s"] - 1)
    print(f"nms_gym/Walk-v0 native vector env, N = 1024, upper_controller='bg': {vb['env_steps_per_s']:.0f} "
          f"env-steps/s ({extra:.0f} % more time per step) [target <= 30 %]")
    if R["walker2d"]:
        m = R["walker2d"]
        print(f"nms_gym/Walk-v0 / Walker2d-v5 real-time factor: {we['rtf'] / m['rtf']:.2f} [target >= 1.5: "
              f"{verdict(we['rtf'] / m['rtf'] >= 1.5)}]")  # fmt: skip
        print(
            f"Walker2d-v5 (MuJoCo {m['mujoco']}): {m['steps_per_s']:.0f} steps/s, {m['rtf']:.0f}x real time; "
            f"nms_gym walker (raw loop) / Walker2d-v5 real-time factor: {one['rtf_per_walker'] / m['rtf']:.2f}"
        )
    else:
        print("Walker2d-v5: skipped (pip install 'nms_gym[bench]')")
    if R["myolegwalk"]:
        m = R["myolegwalk"]
        print(
            f"myoLegWalk-v0 (MyoSuite {m['myosuite']}, MuJoCo {m['mujoco']}, {m['n_actions']} muscles): "
            f"{m['steps_per_s']:.0f} steps/s, {m['rtf']:.1f}x real time; nms_gym walker (raw loop) / myoLegWalk-v0 "
            f"real-time factor: {one['rtf_per_walker'] / m['rtf']:.1f}"
        )
    else:
        print(f"myoLegWalk-v0: skipped (no {args.myosuite_python}: make venv-myosuite)")
    print(f"load average start {R['loadavg_start']}, end {R['loadavg_end']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(R, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
