"""Re-evaluate a run bundle deterministically (weights-only loading) and write DIR/evaluation.json.

python agents/evaluate.py runs/ppo0 [--episodes N]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from _common import evaluate_bundle, load_policy, summary_table


def evaluate(run_dir: str, episodes: int | None = None) -> dict:
    run = Path(run_dir)
    if not (run / "config.json").exists() or not (run / "policy.pt").exists():
        raise FileNotFoundError(f"{run}: not a run bundle (expected config.json and policy.pt)")
    cfg, policy = load_policy(run)
    result = evaluate_bundle(cfg, policy, episodes or cfg.eval_episodes)
    old = run / "evaluation.json"
    if old.exists():
        result["training_wall_s"] = json.loads(old.read_text()).get("training_wall_s")
    old.write_text(json.dumps(result, indent=2))
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", help="a directory written by agents/train.py")
    p.add_argument("--episodes", type=int, default=None, help="number of evaluation episodes (default: the config's)")
    args = p.parse_args(argv)
    result = evaluate(args.run_dir, args.episodes)
    print(json.dumps({k: result[k]["mean"] for k in ("agent", "constant_baseline", "random_baseline")}, indent=2))
    print(summary_table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
