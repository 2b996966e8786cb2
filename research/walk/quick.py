"""Run the walking network once and print its metrics (research helper)."""

import json
import sys
import time

from nms_gym.studies.walking import WalkExperiment, simulate_walk, walk_metrics

dur = float(sys.argv[1]) if len(sys.argv) > 1 else 20.0
net = sys.argv[2] if len(sys.argv) > 2 else "walk"
t0 = time.perf_counter()
run = simulate_walk(WalkExperiment(network=net, duration_s=dur))
m = walk_metrics(run)
print(f"wall {time.perf_counter() - t0:.2f} s; fell={run.fell} {run.fall_reason} at {run.walked_s:.2f} s")
print(json.dumps({k: round(v, 3) for k, v in m.items()}, indent=None))
