"""Hand-tuning aid for nms_gym/loop/walk.toml: a (1+lambda) evolution strategy over symmetric (left = right)
network parameters; the objective is issue 14's walking targets made measurable (a fall costs most; then speed,
stride, ROM, knee flexion, GRF peaks, double support, correlation with result21). Prints every improvement as the
TOML values to paste. Run: .venv/bin/python research/walk/tune.py [n_evals] [duration_s] [seed]"""

from __future__ import annotations

import copy
import math
import sys
import tempfile
import tomllib
from pathlib import Path

import numpy as np

from nms_gym.studies.walking import WalkExperiment, largest_push, simulate_walk, walk_metrics, walks

BASE = tomllib.loads(
    Path(
        __import__("os").environ.get(
            "TUNE_BASE", Path(__file__).resolve().parents[2] / "nms_gym" / "loop" / "walk.toml"
        )
    ).read_text()
)

# (name, path in one leg's tables, lower, upper); applied to both legs
PARAMS = [
    ("hip_w_pf_mn", ("hip", "params", "w_pf_mn"), 0.5, 3.0),
    ("hip_mn_theta_f", ("hip", "flexor", "mn_theta"), 0.0, 0.9),
    ("hip_mn_theta_e", ("hip", "extensor", "mn_theta"), 0.0, 0.9),
    ("hip_sn_theta_f", ("hip", "flexor", "sn_theta"), 0.1, 0.8),
    ("hip_sn_theta_e", ("hip", "extensor", "sn_theta"), -0.6, 0.1),
    ("hip_load_mn_e", ("hip", "load", "mn_e"), -1.0, 3.0),
    ("hip_load_rg_f", ("hip", "load", "rg_f"), -3.0, 1.0),
    ("knee_w_pf_mn", ("knee", "params", "w_pf_mn"), 0.5, 3.0),
    ("knee_mn_theta_f", ("knee", "flexor", "mn_theta"), 0.0, 1.0),
    ("knee_mn_theta_e", ("knee", "extensor", "mn_theta"), 0.0, 1.0),
    ("knee_load_mn_e", ("knee", "load", "mn_e"), -1.0, 3.0),
    ("ankle_w_pf_mn", ("ankle", "params", "w_pf_mn"), 0.5, 3.0),
    ("ankle_mn_theta_f", ("ankle", "flexor", "mn_theta"), 0.0, 1.0),
    ("ankle_mn_theta_e", ("ankle", "extensor", "mn_theta"), 0.0, 1.0),
    ("ankle_load_mn_e", ("ankle", "load", "mn_e"), -1.0, 3.0),
    ("syn_lr", ("syn", "lr"), -3.0, 0.0),
    ("syn_hip_knee", ("syn", "knee"), -2.0, 3.0),
    ("syn_hip_ankle", ("syn", "ankle"), -2.0, 3.0),
    ("syn_hipE_kneeF", ("syn", "hipE_kneeF"), -2.0, 3.0),
    ("knee_sn_theta_f", ("knee", "flexor", "sn_theta"), -1.4, -0.3),
    ("knee_sn_theta_e", ("knee", "extensor", "sn_theta"), -0.6, 0.0),
    ("knee_load_rg_e", ("knee", "load", "rg_e"), -2.0, 2.0),
    ("ankle_load_rg_e", ("ankle", "load", "rg_e"), -2.0, 2.0),
    ("ankle_sn_theta_f", ("ankle", "flexor", "sn_theta"), -0.2, 0.5),
    ("ankle_sn_theta_e", ("ankle", "extensor", "sn_theta"), -0.6, 0.1),
    # reflex structure: per-side SN -> MN weight (negative: limit reflex; positive: stretch reflex) and SN slope sign
    ("knee_e_w_sn", ("knee", "extensor", "w_sn_mn"), -5.0, 5.0),
    ("knee_e_sn_alpha", ("knee", "extensor", "sn_alpha"), -20.0, 20.0),
    ("knee_f_w_sn", ("knee", "flexor", "w_sn_mn"), -5.0, 5.0),
    ("ankle_e_w_sn", ("ankle", "extensor", "w_sn_mn"), -5.0, 5.0),
    ("ankle_e_sn_alpha", ("ankle", "extensor", "sn_alpha"), -20.0, 20.0),
    ("ankle_f_w_sn", ("ankle", "flexor", "w_sn_mn"), -5.0, 5.0),
    ("knee_load_mn_f", ("knee", "load", "mn_f"), -3.0, 3.0),
    ("ankle_load_mn_f", ("ankle", "load", "mn_f"), -3.0, 3.0),
    ("sigma_s", ("cmd", "sigma_s"), 6.0, 16.0),
]


def synapse_param(source: str, target: str) -> str:
    """The ``("syn", ...)`` parameter that sets a synapse's weight (both legs alike): "lr" for the hip flexors' mutual
    inhibition, "hipE_kneeF" for hip E -> knee F, else the target joint ("knee", "ankle": hip -> same-named
    half-centre)."""
    if source.endswith("hip.F") and target.endswith("hip.F"):
        return "lr"
    if source.endswith("hip.E") and target.endswith("knee.F"):
        return "hipE_kneeF"
    return target.split(".")[0][2:]


def _get(raw: dict, path: tuple) -> float:
    joint, table, key = (*path, "")[:3]
    if joint == "syn":
        return next(s["weight"] for s in raw["synapses"] if synapse_param(s["source"], s["target"]) == table)
    if joint == "cmd":
        return 10.0
    c = next(c for c in raw["cpgs"] if c["name"] == f"R_{joint}")
    if key in c.get(table, {}):
        return c[table][key]
    return c.get("params", {}).get(key, 1.0 if key == "w_pf_mn" else 0.0)


def written(v: float) -> float:
    """``v`` at the precision write_toml.py writes (4 significant digits): the set evaluated is the set written."""
    return float(f"{float(v):.4g}")


def apply(x: np.ndarray) -> tuple[dict, float]:
    raw = copy.deepcopy(BASE)
    sigma = 10.0
    for (_, path, _, _), v in zip(PARAMS, x, strict=True):
        joint, table = path[0], path[1]
        v = written(v)
        if joint == "cmd":
            sigma = v
        elif joint == "syn":
            for s in raw["synapses"]:
                if synapse_param(s["source"], s["target"]) == table:
                    s["weight"] = v
        else:
            for c in raw["cpgs"]:
                if c["name"][2:] == joint:
                    c.setdefault(table, {})[path[2]] = v
    return raw, sigma


def _toml(raw: dict) -> str:
    import io

    out = io.StringIO()

    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, list):
            return "[" + ", ".join(val(a) for a in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)

    for k, v in raw.items():
        if not isinstance(v, dict | list) or (isinstance(v, list) and not (v and isinstance(v[0], dict))):
            out.write(f"{k} = {val(v)}\n")
    out.write("[aid]\n" + "".join(f"{k} = {val(v)}\n" for k, v in raw["aid"].items()))
    for c in raw["cpgs"]:
        out.write("[[cpgs]]\n")
        for k, v in c.items():
            if not isinstance(v, dict):
                out.write(f"{k} = {val(v)}\n")
        for k, v in c.items():
            if isinstance(v, dict):
                out.write(f"[cpgs.{k}]\n" + "".join(f"{a} = {val(b)}\n" for a, b in v.items()))
    for s in raw["synapses"]:
        out.write("[[synapses]]\n" + "".join(f"{a} = {val(b)}\n" for a, b in s.items()))
    return out.getvalue()


# weight of each joint's correlation shortfall max(0, target - r): a shortfall of 0.1 costs 0.1 * weight
CORR_W = float(__import__("os").environ.get("TUNE_CORR_W", "4"))
CORR_MARGIN = float(__import__("os").environ.get("TUNE_CORR_MARGIN", "0"))  # aim this far above each target
KNEE_W = {"knee": float(__import__("os").environ.get("TUNE_KNEE_W", "4"))}


def sq(v: float, target: float, scale: float) -> float:
    return 25.0 if not math.isfinite(v) else min(((v - target) / scale) ** 2, 25.0)


LOW_AID = float(__import__("os").environ.get("TUNE_LOW_AID", "0"))  # also try to walk at this aid level (0: off)
LOW_DUR = float(__import__("os").environ.get("TUNE_LOW_DUR", "10"))  # s, for so long
PUSH = float(__import__("os").environ.get("TUNE_PUSH", "0"))  # N: also require recovering this push (0: off)
# BW, the first GRF peak's scale in the objective (0.15: a peak beyond 1.9 BW hits the cap of 25 and has no slope)
GRF_SCALE = float(__import__("os").environ.get("TUNE_GRF_SCALE", "0.15"))


def cost(x: np.ndarray, duration: float, tmp: Path) -> tuple[float, dict]:
    raw, sigma = apply(x)
    tmp.write_text(_toml(raw))
    extra = 0.0
    if LOW_AID > 0:
        try:
            low = simulate_walk(WalkExperiment(network=str(tmp), duration_s=LOW_DUR, sigma_s=sigma, aid=LOW_AID))
            extra = 3.0 * (LOW_DUR - low.walked_s) * 10.0 / LOW_DUR + (0.0 if walks(low) else 15.0)
        except Exception:
            extra = 30.0
    if PUSH > 0:  # item 7: a push of PUSH N for 0.1 s at mid-stance, each way, then still walking 10 s
        for direction in (1.0, -1.0):
            try:
                got, _ = largest_push(WalkExperiment(network=str(tmp), sigma_s=sigma), direction, forces=(PUSH,))
            except Exception:
                got = 0.0
            extra += 0.0 if got >= PUSH else 15.0
    try:
        run = simulate_walk(WalkExperiment(network=str(tmp), duration_s=duration, sigma_s=sigma, settle_s=4.0))
    except Exception as exc:
        return 1e3, {"error": str(exc)}
    m = walk_metrics(run)
    c = 0.0
    if run.fell:
        c += 200.0 + 20.0 * (duration - run.walked_s)
    elif not walks(run, m):  # no fall, but no gait either (e.g. hanging in the harness, shuffling; since fda8771
        # also a mean hip below the harness's rest height, which the sag term below penalises too: a search run
        # before that commit, such as walk_tuned.json's, does not reproduce exactly)
        c += 100.0
    # sagging onto the harness (slack above 0.88 m) is not walking: the hip over the last half
    late = run.t >= 0.5 * run.t[-1]
    c += 40.0 * max(0.0, 0.9 - float(run.x[late, 1].mean())) / 0.05
    c += 4 * sq(m["speed_m_s"], 1.2, 0.15) + sq(m["stride_time_s"], 1.1, 0.1) + sq(m["hip_rom_deg"], 42, 6)
    c += sq(m["knee_peak_flexion_deg"], 60, 10) + sq(m["grf_first_peak_bw"], 1.15, GRF_SCALE)
    c += (
        sq(m["stride_time_cv_pct"], 1.5, 2.0)
        + sq(m["grf_second_peak_bw"], 1.15, 0.15)
        + sq(m["double_support_pct"], 22, 7)
        + sq(m["swing_pct"], 38, 6)
    )
    for j, tgt in (("hip", 0.8), ("knee", 0.8), ("ankle", 0.5)):
        tgt += CORR_MARGIN
        v = m[f"corr_{j}"]
        c += KNEE_W.get(j, CORR_W) * (max(0.0, tgt - v) if math.isfinite(v) else 2.0)
    return c + extra, m


def main() -> None:
    n_evals = int(sys.argv[1]) if len(sys.argv) > 1 else 500
    duration = float(sys.argv[2]) if len(sys.argv) > 2 else 16.0
    rng = np.random.default_rng(int(sys.argv[3]) if len(sys.argv) > 3 else 0)
    lo = np.array([p[2] for p in PARAMS])
    hi = np.array([p[3] for p in PARAMS])
    x = np.array([_get(BASE, p[1]) for p in PARAMS])
    if len(sys.argv) > 4:  # a start point: the JSON of a printed "x = {...}"
        import json

        start = json.loads(Path(sys.argv[4]).read_text())
        x = np.array([start.get(p[0], v) for p, v in zip(PARAMS, x, strict=True)])
    x = np.clip(x, lo, hi)
    tmp = Path(tempfile.mkdtemp()) / "walk_try.toml"
    best, m = cost(x, duration, tmp)
    print(f"start cost {best:.2f}", m, flush=True)
    step = 0.15 * (hi - lo)
    for i in range(n_evals):
        y = np.clip(x + step * rng.standard_normal(x.size) * (rng.random(x.size) < 0.4), lo, hi)
        c, my = cost(y, duration, tmp)
        if c < best:
            best, x, m = c, y, my
            step *= 1.2
            print(
                f"[{i}] cost {best:.2f}", {k: round(v, 3) for k, v in m.items() if not isinstance(v, str)}, flush=True
            )
            print("   x =", {p[0]: written(v) for p, v in zip(PARAMS, x, strict=True)}, flush=True)
        else:
            step *= 0.98
        step = np.maximum(step, 0.01 * (hi - lo))
    print("final", {p[0]: written(v) for p, v in zip(PARAMS, x, strict=True)})


if __name__ == "__main__":
    main()
