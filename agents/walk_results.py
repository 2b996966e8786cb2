"""The Walk-v0 results: trained upper controllers against the constant-command and random baselines, at the aid
levels where the best constant command stops walking, over 60-s episodes.

    python agents/walk_results.py runs/ppo_walk runs/ppo_walk_per_leg --out docs/walk_agents

Each ``RUN_DIR/seed*`` bundle (``agents/train.py`` with ``configs/agents/ppo_walk*.toml``) is evaluated
deterministically, with the baselines of ``nms_gym.evaluation.baselines`` (the walker's own command, the best
constant of ``research/walk_env/constant_commands.py``'s grid, random), over ``--episodes`` episodes of
``--seconds`` s at each ``--aids`` level, with ``initial_noise`` rad of joint-angle noise at reset (so that the
episodes differ; Walk-v0's default start is result21's node exactly). Writes ``walk_agents.md`` (the tables),
``walk_agents.json`` (every number) and ``learning_curves.png`` (evaluation return and the curriculum's aid level
over training steps, per seed).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from _common import load_policy, read_json

COLUMNS = (
    ("length_s", "time walked (s)", "{:.1f}"),
    ("return", "return", "{:.0f}"),
    ("clinical_speed_m_s", "speed (m/s)", "{:.3f}"),
    ("speed_error", "speed error vs 1.1 m/s", "{:.3f}"),
    ("clinical_stride_length_m", "stride (m)", "{:.3f}"),
    ("clinical_cadence_steps_min", "cadence (steps/min)", "{:.0f}"),
    ("clinical_aid_positive_work_j_per_s", "aid + work (J/s)", "{:.2f}"),
    ("clinical_harness_impulse_pct_bw", "harness impulse (% BW)", "{:.2f}"),
    ("clinical_guidance_impulse_n_s_per_s", "guidance impulse (N s/s)", "{:.1f}"),
    ("clinical_pitch_moment_rms_n_m", "pitch moment RMS (N m)", "{:.1f}"),
    ("clinical_effort_mean_u2", "effort (mean u²)", "{:.4f}"),
    ("clinical_hip_rom_deg", "hip ROM (°)", "{:.1f}"),
    ("clinical_knee_peak_flexion_deg", "knee peak (°)", "{:.1f}"),
    ("clinical_double_support_pct", "double support (%)", "{:.1f}"),
)


def evaluate_at(policy, env_id: str, env_kwargs: dict, aid: float, episodes: int, seconds: float,
                noise: float) -> dict:  # fmt: skip
    from nms_gym.evaluation import evaluate_policy

    steps = round(seconds / 0.02)
    kw = {**env_kwargs, "aid": aid, "initial_noise": noise, "max_episode_steps": steps, "episode_steps": steps}
    res = evaluate_policy(policy, env_id, episodes=episodes, seed=20_000, env_kwargs=kw)
    for row in res["episodes"]:
        row["speed_error"] = abs(row.get("clinical_speed_m_s", np.nan) - 1.1)
    res["walked_full"] = int(sum(r["length_s"] >= seconds - 1e-9 for r in res["episodes"]))
    return res


def _cell(values: list[float], fmt: str) -> str:
    v = np.array(values, dtype=float)
    ok = v[np.isfinite(v)]
    if ok.size == 0:
        return "–"
    return fmt.format(ok.mean()) + (f" ± {fmt.format(ok.std())}" if ok.size > 1 else "")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("runs", nargs="+", type=Path, help="folders holding seed*/ bundles")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--aids", type=float, nargs="*", default=[0.3, 0.25, 0.2])
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--noise", type=float, default=0.02)
    args = ap.parse_args()
    from nms_gym.evaluation import baselines

    args.out.mkdir(parents=True, exist_ok=True)
    result: dict = {"aids": args.aids, "episodes": args.episodes, "seconds": args.seconds, "noise": args.noise,
                    "groups": {}}  # fmt: skip
    curves = {}
    for root in args.runs:
        bundles = sorted(p for p in root.glob("seed*") if (p / "policy.pt").exists())
        if not bundles:
            print(f"walk_results.py: error: no bundles in {root}", file=sys.stderr)
            return 2
        group: dict = {"agents": {}, "baselines": {}}
        cfg = None
        for b in bundles:
            cfg, policy = load_policy(b)
            group["agents"][b.name] = {str(a): evaluate_at(policy, cfg.env_id, cfg.env_kwargs, a, args.episodes,
                                                          args.seconds, args.noise) for a in args.aids}  # fmt: skip
            ev = np.load(b / "evaluations.npz") if (b / "evaluations.npz").exists() else None
            tr = read_json(b / "training.json")
            curves[f"{root.name}/{b.name}"] = {
                "eval": None if ev is None else (ev["timesteps"].tolist(), ev["results"].mean(axis=1).tolist()),
                "curriculum": tr.get("curriculum", []), "wall_s": tr.get("wall_s")}  # fmt: skip
            print(f"{root.name}/{b.name}: " + ", ".join(
                f"aid {a}: {group['agents'][b.name][str(a)]['walked_full']}/{args.episodes} walk {args.seconds:g} s"
                for a in args.aids))  # fmt: skip
        import gymnasium as gym

        import nms_gym  # noqa: F401

        probe = gym.make(cfg.env_id, **cfg.env_kwargs)
        dim = int(probe.action_space.shape[0])
        for name, base in baselines(cfg.env_id, 20_000, dim).items():
            group["baselines"][name] = {str(a): evaluate_at(base, cfg.env_id, cfg.env_kwargs, a, args.episodes,
                                                           args.seconds, args.noise) for a in args.aids}  # fmt: skip
        group["env_kwargs"] = cfg.env_kwargs
        result["groups"][root.name] = group
    (args.out / "walk_agents.json").write_text(json.dumps(result, indent=1, default=float))
    head = (f"Walk-v0, {args.episodes} episodes of {args.seconds:g} s per controller and aid level (initial joint "
            f"noise ±{args.noise:g} rad); mean ± sd over the episodes.")
    lines = [head, ""]
    for gname, group in result["groups"].items():
        for a in args.aids:
            lines += [f"**{gname}, aid {a:g}**", "",
                      "| controller | walked full episode | " + " | ".join(c[1] for c in COLUMNS) + " |",
                      "|---|---|" + "---|" * len(COLUMNS)]  # fmt: skip
            rows = [(f"PPO {s}", r[str(a)]) for s, r in group["agents"].items()]
            rows += [(n.replace("_baseline", ""), r[str(a)]) for n, r in group["baselines"].items()]
            for name, res in rows:
                eps = res["episodes"]
                cells = [_cell([e.get(k, np.nan) for e in eps], fmt) for k, _, fmt in COLUMNS]
                lines.append(f"| {name} | {res['walked_full']}/{len(eps)} | " + " | ".join(cells) + " |")
            lines.append("")
    (args.out / "walk_agents.md").write_text("\n".join(lines))
    print("\n".join(lines))
    try:
        from nms_gym.studies.plotting import new_figure

        fig, axs = new_figure(1, 2, figsize=(11, 3.6))
        for label, c in curves.items():
            if c["eval"]:
                axs[0].plot(c["eval"][0], c["eval"][1], label=label)
            if c["curriculum"]:
                h = np.array(c["curriculum"], dtype=float)
                axs[1].step(h[:, 0], h[:, 1], where="post", label=label)
        axs[0].set_xlabel("training steps")
        axs[0].set_ylabel("evaluation return (20-s episodes)")
        axs[1].set_xlabel("training steps")
        axs[1].set_ylabel("curriculum's aid level")
        axs[0].legend(frameon=False, fontsize=7)
        fig.tight_layout()
        fig.savefig(args.out / "learning_curves.png", dpi=110)
    except ImportError:  # pragma: no cover - matplotlib is in the [plot] extra
        pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
