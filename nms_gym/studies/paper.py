"""The seed paper's experiment (Figs. 5–9) as one function, with its metrics and figures.

Trunk held at (0, 1 m, 0); the right-hip CPG drives R Iliopsoas (MN_F) and R Glutei (MN_E); the hip-angle
sensory neurons (SN) inhibit the motoneurons. The paper shows two runs, and so does this module:

* the **limit-cycle run** (Figs. 5–7) at the paper's constant command (σs 10, α_MLR 1, θ_MLR 0);
* the **speed-step run** (Figs. 8–9): σs stepped at ``step_time`` from a faster to a slower rhythm ("solid line for
  initial higher speed before 30 seconds, dashed line for lower speed after 30 seconds"; the paper gives no values).

and a few short **probe runs** that make the paper's statements measurable: the SN switched off (are they what limits
the swing?), a +20 % PF → MN drive (is the limit soft but firm?), θ_MLR = ±2 (the flexion/extension balance) and
α_MLR = 0 (rhythm deletion). The network is a packaged loop file (``network``): ``hip_swing_v1`` (the default, the
paper's set-up without ground, ``nms_gym/HipSwing-v1``) or ``hip_swing`` (the v0 set, whose toe strikes the ground).

>>> exp = HipSwingExperiment(duration=8.0, step_time=4.0, cycle_duration=8.0, probe_duration=8.0)  # doctest: +SKIP
>>> result = run_hip_swing(exp)                                                                    # doctest: +SKIP
>>> result.metrics["period_after_s"] > result.metrics["period_before_s"]                           # doctest: +SKIP
True
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .._limits import check_recording
from ..body import layout
from ..loop import ClosedLoop, LoopConfig, LoopTrace
from ..loop.config import PACKAGED_NETWORKS
from ..neural import CPGTrace, MLRCommand, simulate_cpg
from ..signals import cycles, orbit_distance, periods, phase_lag, resample_cycle

__all__ = ["HipSwingExperiment", "HipSwingResult", "hip_swing_metrics", "run_hip_swing", "write_outputs"]

STRONG_DRIVE_FACTOR = 1.2
"""The "+20 % PF → MN drive" probe: both motoneurons' PF weight times this [issue 12]."""
THETA_PROBE = 2.0
"""V units, the θ_MLR of the balance probes (±): half the command's range [design]."""
PF_ACTIVE_LEVEL = 0.5
"""1, a PF output above this counts as active in the duty cycles (the sigmoid's midpoint) [design]."""


@dataclass(frozen=True)
class HipSwingExperiment:
    """Settings of the reproduction (the defaults are the ones behind the README figures).

    The speed step's default, σs 12 → 10, is a faster → slower step as the caption asks, between two single-loop
    orbits (as in the paper's Fig. 9). With the tuned v1 network its first swing exceeds both steady swings, by
    0.013 rad: a small overshoot. Larger ones appear only between multi-loop orbits (14 → 8: +0.17 rad); steps from
    σs 10 or 11 to a slower rhythm show none (the swing decays onto the slower orbit). The README lists them.
    """

    network: str = "hip_swing_v1"  # packaged loop file (nms_gym/loop/<network>.toml)
    sigma_s: float = 10.0  # 1, the paper's command in the limit-cycle and probe runs (period 1.154 s, PatternOsc0)
    cycle_duration: float = 30.0  # s, the limit-cycle run (measured over its second half)
    duration: float = 60.0  # s, the speed-step run
    step_time: float = 30.0  # s, instant of the σs step
    sigma_s_before: float = 12.0  # 1, RG slow conductance before the step (a higher speed: period 1.000 s)
    sigma_s_after: float = 10.0  # 1, after the step: a lower speed (period 1.154 s)
    i_inj: float = 0.0  # 1 (current units), tonic injected current (+ to F, - to E)
    i_inj_amplitude: float = 0.0  # 1, amplitude of the sinusoidal i_inj the paper mentions (0 = off)
    i_inj_frequency: float = 0.0  # Hz
    probe_duration: float = 24.0  # s, each probe run (measured over its last 10 s, or its second half if shorter)
    sample_dt: float = 0.001  # s, recording interval (= the loop substep)
    settle_tol_rad: float = 0.01  # rad, a cycle is "settled" within this phase-plane distance of the final orbit

    def __post_init__(self) -> None:
        if self.network not in PACKAGED_NETWORKS:
            raise ValueError(f"network: expected a packaged network {list(PACKAGED_NETWORKS)}, got {self.network!r}")
        for name in ("sigma_s", "cycle_duration", "duration", "step_time", "sigma_s_before", "sigma_s_after",
                     "probe_duration", "sample_dt", "settle_tol_rad"):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a positive finite number, got {v!r}")
        for name in ("i_inj", "i_inj_amplitude", "i_inj_frequency"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v)):
                raise ValueError(f"{name}: expected a finite number, got {v!r}")
        if not self.step_time < self.duration:
            raise ValueError(f"step_time: must be before the end of the run ({self.duration} s), got {self.step_time}")
        per_sample = 8 * (layout.NSTATES + 5 + 2 * layout.NMUS + 6 + 1)  # (a lower bound: one CPG's loop)
        for name in ("duration", "cycle_duration", "probe_duration"):
            check_recording("HipSwingExperiment", f"{name} = {getattr(self, name):g} s at sample_dt = "
                            f"{self.sample_dt:g} s", getattr(self, name) / self.sample_dt + 1, per_sample,
                            f"shorten {name} or raise sample_dt")  # fmt: skip

    def command(self) -> MLRCommand:
        """The MLR command of the speed-step run."""
        return MLRCommand(
            i0=self.i_inj,
            i_amplitude=self.i_inj_amplitude,
            i_frequency=self.i_inj_frequency,
            sigma_s=self.sigma_s_before,
            sigma_s_steps=((self.step_time, self.sigma_s_after),),
        )

    def cycle_command(self, **changes: float) -> MLRCommand:
        """The MLR command of the limit-cycle run (the paper's constant command), with probe changes."""
        base = {"i0": self.i_inj, "i_amplitude": self.i_inj_amplitude, "i_frequency": self.i_inj_frequency,
                "sigma_s": self.sigma_s}  # fmt: skip
        return MLRCommand(**{**base, **changes})


@dataclass(frozen=True)
class HipSwingResult:
    """The runs of :func:`run_hip_swing`.

    Attributes:
        experiment: the settings.
        cycle: the limit-cycle run (Figs. 6–7).
        trace: the speed-step run (Figs. 8–9).
        rg_open_loop: the RG alone with no input at ``sigma_s`` (Fig. 5).
        probes: probe name → (hip min, hip max, hip mean) in rad over the probe's measured window.
        metrics: :func:`hip_swing_metrics`.
    """

    experiment: HipSwingExperiment
    cycle: LoopTrace
    trace: LoopTrace
    rg_open_loop: CPGTrace
    probes: dict[str, tuple[float, float, float]]
    metrics: dict[str, float]


def _with_sides(cfg: LoopConfig, change: Callable[[float, float], dict]) -> LoopConfig:
    """``cfg`` with the first CPG's two sides changed: ``change(w_pf_mn, w_sn_mn)`` of the side -> its new fields."""
    c = cfg.cpgs[0]
    pf, pe = c.side_params()
    flex = dataclasses.replace(c.flexor, **change(pf.w_pf_mn, pf.w_sn_mn))
    ext = dataclasses.replace(c.extensor, **change(pe.w_pf_mn, pe.w_sn_mn))
    return dataclasses.replace(cfg, cpgs=(dataclasses.replace(c, flexor=flex, extensor=ext), *cfg.cpgs[1:]))


def probe_loops(cfg: LoopConfig) -> dict[str, LoopConfig]:
    """The networks of the probe runs: ``"no_sn"`` (SN → MN weight 0) and ``"strong_drive"`` (PF → MN × 1.2)."""
    return {
        "no_sn": _with_sides(cfg, lambda w_pf, w_sn: {"w_sn_mn": 0.0}),
        "strong_drive": _with_sides(cfg, lambda w_pf, w_sn: {"w_pf_mn": STRONG_DRIVE_FACTOR * w_pf}),
    }


def _probe_window(t: np.ndarray) -> np.ndarray:
    return t >= t[-1] - min(10.0, t[-1] / 2)


def run_hip_swing(
    experiment: HipSwingExperiment | None = None,
    progress: Callable[[float], None] | None = None,
) -> HipSwingResult:
    """Run the experiment's runs and compute its metrics (see :func:`hip_swing_metrics`).

    ``progress`` is called with the simulated time of the speed-step run (the longest).
    """
    exp = HipSwingExperiment() if experiment is None else experiment
    cfg = LoopConfig.packaged(exp.network)
    loop = ClosedLoop(cfg)
    cycle = loop.simulate(exp.cycle_duration, exp.cycle_command(), sample_dt=exp.sample_dt)
    trace = loop.simulate(exp.duration, exp.command(), sample_dt=exp.sample_dt, progress=progress)
    pf, _ = loop.side_params[0]
    rg = simulate_cpg(pf.replace(sigma_s=exp.sigma_s), t_end=min(exp.cycle_duration, 20.0), dt=1e-3)
    runs: dict[str, LoopTrace] = {}
    for name, pcfg in probe_loops(cfg).items():
        runs[name] = ClosedLoop(pcfg).simulate(exp.probe_duration, exp.cycle_command(), sample_dt=exp.sample_dt)
    for name, changes in (("theta_minus", {"theta_MLR": -THETA_PROBE}), ("theta_plus", {"theta_MLR": THETA_PROBE}),
                          ("alpha_zero", {"alpha_MLR": 0.0})):  # fmt: skip
        runs[name] = loop.simulate(exp.probe_duration, exp.cycle_command(**changes), sample_dt=exp.sample_dt)
    contact = max(_max_contact_force(loop, tr) for tr in (cycle, trace))
    limit = math.radians(loop.body.params.joints.hip_min_deg)
    metrics = hip_swing_metrics(exp, cycle, trace, rg, runs, contact_max_force_n=contact, hip_limit_min_rad=limit)
    return HipSwingResult(exp, cycle, trace, rg, _probe_summary(runs), metrics)


def _max_contact_force(loop: ClosedLoop, tr: LoopTrace) -> float:
    """Largest resultant ground-contact force (N) on either foot over a run (0 without ground)."""
    grf = loop.body.dynamics(tr.x, tr.u).grf
    return float(max(np.hypot(grf[:, 0], grf[:, 1]).max(), np.hypot(grf[:, 3], grf[:, 4]).max()))


def _probe_summary(runs: dict[str, LoopTrace]) -> dict[str, tuple[float, float, float]]:
    out = {}
    for name, tr in runs.items():
        hip = tr.joint("R_hip")[_probe_window(tr.t)]
        out[name] = (float(hip.min()), float(hip.max()), float(hip.mean()))
    return out


def _phase_cycles(t, hip, speed, t0, t1, omega, level):
    """Phase-resampled (angle, speed/omega) cycles of the hip starting in [t0, t1)."""
    sig = np.stack([hip, speed / omega], axis=1)
    out = []
    for a, b in cycles(t, hip, level=level, t_from=t0):
        if b <= t1:
            out.append(((a, b), resample_cycle(t, sig, a, b, 400)))
    return out


def _duty(pf: np.ndarray) -> float:
    return float(np.mean(pf > PF_ACTIVE_LEVEL))


def hip_swing_metrics(
    exp: HipSwingExperiment,
    cycle: LoopTrace,
    trace: LoopTrace,
    rg: CPGTrace,
    probes: dict[str, LoopTrace],
    *,
    contact_max_force_n: float,
    hip_limit_min_rad: float,
) -> dict[str, float]:
    """The reproduction metrics.

    Definitions (phase plane: hip angle θ and θ̇/ω, ω = 2π/period, both in rad). Limit-cycle run, second half:

    * ``rg_period_s``: period of the RG alone with no input (V_F up-crossings) at σs = ``sigma_s``.
    * ``antiphase_lag_cycles``: lag of V_E's up-crossings behind V_F's in the closed loop, in cycles.
    * ``hip_min_rad`` / ``hip_max_rad`` / ``hip_mean_rad``: the settled hip angle;
      ``hip_passive_limit_min_rad``: the −30° passive extension limit it is compared with.
    * ``period_s``: mean hip-cycle period; ``orbit_repeatability_rad``: max phase-plane distance between
      consecutive settled cycles.
    * ``flexor_mn_peak`` / ``extensor_mn_peak``: MN_F and MN_E maxima; ``knee_min_rad`` / ``knee_max_rad``.
    * ``ground_contact_max_force_n``: the largest resultant contact force on either foot in the limit-cycle and
      speed-step runs (0 = the legs never touch the ground).

    Speed-step run (settled windows: the second half before the step, the second half after it):

    * ``period_before_s`` / ``period_after_s``: mean hip-cycle period (hip up-crossings of its mean).
    * ``cycles_to_settle_after_step``: complete hip cycles after the step farther than ``settle_tol_rad`` from the
      final orbit (0 = the first full cycle after the step is already on it; −1 = no complete cycle).
    * ``steady_amplitude_before_step_rad``, ``first_swing_amplitude_after_step_rad``,
      ``steady_amplitude_after_step_rad``: peak-to-peak hip angle of the last complete cycle before the step, of the
      first complete cycle after it and of the final cycle.
    * ``larger_first_swing_after_step``: the first swing exceeds *both* steady swings by more than ``settle_tol_rad``
      (the paper's "one swing with higher amplitude").

    Probe runs at the limit-cycle command (last 10 s of each):

    * ``hip_min_no_sn_rad`` / ``hip_max_no_sn_rad``: hip range with the SN → MN weight 0 on both motoneurons.
    * ``hip_min_strong_drive_rad`` / ``hip_max_strong_drive_rad``: hip range with both PF → MN weights × 1.2.
    * ``theta_mlr_mean_hip_shift_rad``: mean hip angle at θ_MLR = +2 minus at θ_MLR = −2;
      ``pf_duty_flexor_theta_minus`` … ``pf_duty_extensor_theta_plus``: fraction of time each PF output is > 0.5.
    * ``alpha_mlr_zero_mn_flexor`` / ``alpha_mlr_zero_mn_extensor``: mean MN outputs at α_MLR = 0 (PF = 0.5);
      ``alpha_mlr_zero_hip_ptp_rad``: the hip's peak-to-peak angle then; ``alpha_mlr_zero_rg_period_s``: the RG's
      period then (the rhythm is kept).
    """
    t = cycle.t
    hip = cycle.joint("R_hip")
    speed = cycle.joint_speed("R_hip")
    settled = t >= cycle.t[-1] / 2
    level = float(hip[settled].mean())
    pc = periods(t[settled], hip[settled], level=level)
    period = float(pc.mean()) if pc.size else math.nan
    cyc = _phase_cycles(t, hip, speed, t[-1] / 2, t[-1], 2 * math.pi / period, level) if pc.size else []
    rep = max((orbit_distance(a[1], b[1]) for a, b in itertools.pairwise(cyc)), default=math.nan)
    rg_p = periods(rg.t, rg.V_F, t_from=rg.t[-1] / 2)
    rgs = cycle.rg(0)
    lag = phase_lag(t, rgs[:, 0], rgs[:, 2], t_from=t[-1] / 2)
    lay = cycle.layers[settled, 0]
    knee = cycle.joint("R_knee")[settled]

    out: dict[str, float] = {
        "rg_period_s": float(rg_p.mean()) if rg_p.size else math.nan,
        "antiphase_lag_cycles": float(lag),
        "hip_min_rad": float(hip[settled].min()),
        "hip_max_rad": float(hip[settled].max()),
        "hip_mean_rad": level,
        "hip_passive_limit_min_rad": hip_limit_min_rad,
        "period_s": period,
        "orbit_repeatability_rad": float(rep),
        "flexor_mn_peak": float(lay[:, 2].max()),
        "extensor_mn_peak": float(lay[:, 3].max()),
        "knee_min_rad": float(knee.min()),
        "knee_max_rad": float(knee.max()),
        "ground_contact_max_force_n": contact_max_force_n,
    }
    out.update(_step_metrics(exp, trace))

    def window(name: str) -> tuple[np.ndarray, LoopTrace]:
        tr = probes[name]
        return _probe_window(tr.t), tr

    for name, key in (("no_sn", "no_sn"), ("strong_drive", "strong_drive")):
        w, tr = window(name)
        out[f"hip_min_{key}_rad"] = float(tr.joint("R_hip")[w].min())
        out[f"hip_max_{key}_rad"] = float(tr.joint("R_hip")[w].max())
    means = {}
    for name, suffix in (("theta_minus", "theta_minus"), ("theta_plus", "theta_plus")):
        w, tr = window(name)
        means[name] = float(tr.joint("R_hip")[w].mean())
        out[f"pf_duty_flexor_{suffix}"] = _duty(tr.layers[w, 0, 0])
        out[f"pf_duty_extensor_{suffix}"] = _duty(tr.layers[w, 0, 1])
    out["theta_mlr_mean_hip_shift_rad"] = means["theta_plus"] - means["theta_minus"]
    w, tr = window("alpha_zero")
    out["alpha_mlr_zero_mn_flexor"] = float(tr.layers[w, 0, 2].mean())
    out["alpha_mlr_zero_mn_extensor"] = float(tr.layers[w, 0, 3].mean())
    out["alpha_mlr_zero_hip_ptp_rad"] = float(np.ptp(tr.joint("R_hip")[w]))
    pz = periods(tr.t[w], tr.rg(0)[w, 0])
    out["alpha_mlr_zero_rg_period_s"] = float(pz.mean()) if pz.size else math.nan
    return out


def _step_metrics(exp: HipSwingExperiment, trace: LoopTrace) -> dict[str, float]:
    t = trace.t
    hip = trace.joint("R_hip")
    speed = trace.joint_speed("R_hip")
    ts, te = exp.step_time, exp.duration
    before = (t >= ts / 2) & (t < ts)
    after = t >= ts + (te - ts) / 2
    level_b = float(hip[before].mean())
    level_a = float(hip[after].mean())
    pb = periods(t[before], hip[before], level=level_b)
    pa = periods(t[after], hip[after], level=level_a)
    period_before = float(pb.mean()) if pb.size else math.nan
    period_after = float(pa.mean()) if pa.size else math.nan
    cyc_b = _phase_cycles(t, hip, speed, ts / 2, ts, 2 * math.pi / period_before, level_b) if pb.size else []
    cyc_a = _phase_cycles(t, hip, speed, ts, te, 2 * math.pi / period_after, level_a) if pa.size else []
    final = cyc_a[-1][1] if cyc_a else None
    n_settle = 0 if cyc_a else -1  # -1: no complete cycle after the step
    for _, c in cyc_a:
        if orbit_distance(c, final) <= exp.settle_tol_rad:
            break
        n_settle += 1
    steady_before = float(np.ptp(cyc_b[-1][1][:, 0])) if cyc_b else math.nan
    first = float(np.ptp(cyc_a[0][1][:, 0])) if cyc_a else math.nan
    steady_after = float(np.ptp(final[:, 0])) if final is not None else math.nan
    return {
        "period_before_s": period_before,
        "period_after_s": period_after,
        "cycles_to_settle_after_step": int(n_settle),
        "steady_amplitude_before_step_rad": steady_before,
        "first_swing_amplitude_after_step_rad": first,
        "steady_amplitude_after_step_rad": steady_after,
        "larger_first_swing_after_step": bool(first > max(steady_before, steady_after) + exp.settle_tol_rad),
    }


# ---------------------------------------------------------------------------------------------------------------
def write_outputs(result: HipSwingResult, out: str | Path) -> list[Path]:
    """Write ``metrics.json`` and fig5–fig9 (PNG) into ``out``; returns the written paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    probes = {
        k: dict(zip(("hip_min_rad", "hip_max_rad", "hip_mean_rad"), v, strict=True)) for k, v in result.probes.items()
    }
    doc = {"experiment": asdict(result.experiment), "metrics": result.metrics, "probes": probes}
    (out / "metrics.json").write_text(json.dumps(doc, indent=2) + "\n")
    from . import paper_figures as figures  # matplotlib is an optional dependency: imported only here

    paths = figures.hip_swing_figures(result, out)
    return [out / "metrics.json", *paths]
