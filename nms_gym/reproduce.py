"""The seed paper's experiment (Figs. 5–9) as one function, with its metrics and figures.

Trunk held at (0, 1 m, 0); the right-hip CPG drives R Iliopsoas (MN_F) and R Glutei (MN_E); the hip-angle
sensory neurons inhibit the motoneurons. σs is stepped at ``step_time`` and the hip settles on a new orbit.

>>> exp = HipSwingExperiment(duration=8.0, step_time=4.0)   # doctest: +SKIP
>>> result = run_hip_swing(exp)                              # doctest: +SKIP
>>> result.metrics["period_after_s"] > result.metrics["period_before_s"]  # doctest: +SKIP
True
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .loop import ClosedLoop, LoopTrace
from .neural import CPGTrace, MLRCommand, simulate_cpg
from .signals import cycles, orbit_distance, periods, phase_lag, resample_cycle


@dataclass(frozen=True)
class HipSwingExperiment:
    """Settings of the reproduction run (the defaults are the ones behind the README figures).

    The paper steps σs from a higher to a lower speed ("solid line for initial higher speed before 30 seconds,
    dashed line for lower speed after 30 seconds"); its exact σs values are not given.
    """

    duration: float = 60.0  # s
    step_time: float = 30.0  # s, instant of the σs step
    sigma_s_before: float = 10.0  # 1, RG slow conductance before the step (period 1.154 s, the author's PatternOsc0)
    sigma_s_after: float = 8.0  # 1, after the step: a lower speed (period 1.404 s)
    i_inj: float = 0.0  # 1 (current units), tonic injected current (+ to F, - to E)
    i_inj_amplitude: float = 0.0  # 1, amplitude of the sinusoidal i_inj the paper mentions (0 = off)
    i_inj_frequency: float = 0.0  # Hz
    sample_dt: float = 0.001  # s, recording interval (= the loop substep)
    settle_tol_rad: float = 0.01  # rad, a cycle is "settled" within this phase-plane distance of the final orbit

    def __post_init__(self) -> None:
        for name in ("duration", "step_time", "sigma_s_before", "sigma_s_after", "sample_dt", "settle_tol_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a positive finite number, got {v!r}")
        if not self.step_time < self.duration:
            raise ValueError(f"step_time: must be before the end of the run ({self.duration} s), got {self.step_time}")

    def command(self) -> MLRCommand:
        """The MLR command of the run."""
        return MLRCommand(
            i0=self.i_inj,
            i_amplitude=self.i_inj_amplitude,
            i_frequency=self.i_inj_frequency,
            sigma_s=self.sigma_s_before,
            sigma_s_steps=((self.step_time, self.sigma_s_after),),
        )


@dataclass(frozen=True)
class HipSwingResult:
    experiment: HipSwingExperiment
    trace: LoopTrace  # the closed loop
    rg_open_loop: CPGTrace  # the RG alone with no input (Fig. 5)
    metrics: dict[str, float]


def run_hip_swing(
    experiment: HipSwingExperiment | None = None,
    loop: ClosedLoop | None = None,
    progress: Callable[[float], None] | None = None,
) -> HipSwingResult:
    """Run the experiment and compute its metrics (see :func:`hip_swing_metrics`)."""
    exp = HipSwingExperiment() if experiment is None else experiment
    loop = ClosedLoop() if loop is None else loop
    trace = loop.simulate(exp.duration, exp.command(), sample_dt=exp.sample_dt, progress=progress)
    pf, _ = loop.side_params[0]
    rg = simulate_cpg(pf.replace(sigma_s=exp.sigma_s_before), t_end=min(exp.step_time, 20.0), dt=1e-3)
    return HipSwingResult(exp, trace, rg, hip_swing_metrics(exp, trace, rg))


def _phase_cycles(t, hip, speed, t0, t1, omega, level):
    """Phase-resampled (angle, speed/omega) cycles of the hip starting in [t0, t1)."""
    sig = np.stack([hip, speed / omega], axis=1)
    out = []
    for a, b in cycles(t, hip, level=level, t_from=t0):
        if b <= t1:
            out.append(((a, b), resample_cycle(t, sig, a, b, 400)))
    return out


def hip_swing_metrics(exp: HipSwingExperiment, trace: LoopTrace, rg: CPGTrace) -> dict[str, float]:
    """The reproduction metrics.

    Definitions (phase plane: hip angle θ and θ̇/ω, ω = 2π/period, both in rad):

    * ``rg_period_s``: period of the RG alone with no input (V_F up-crossings), at σs before the step.
    * ``antiphase_lag_cycles``: lag of V_E's up-crossings behind V_F's in the closed loop, in cycles.
    * ``hip_min_rad`` / ``hip_max_rad``: extremes of the settled hip angle in the second half before the step.
    * ``period_before_s`` / ``period_after_s``: mean hip-cycle period (hip up-crossings of its mean) in the
      settled windows before and after the step.
    * ``orbit_repeatability_rad``: max phase-plane distance between consecutive settled cycles before the step.
    * ``cycles_to_settle_after_step``: number of complete hip cycles after the step that are farther than
      ``settle_tol_rad`` from the final orbit (0 = the first full cycle after the step is already on it).
    * ``first_swing_amplitude_after_step_rad`` / ``steady_amplitude_after_step_rad``: peak-to-peak hip angle of
      the first complete cycle after the step and of the final cycle.
    * ``flexor_mn_peak`` / ``extensor_mn_peak``: MN_F and MN_E maxima over the settled window before the step.
    """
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
    rep = max((orbit_distance(a[1], b[1]) for a, b in itertools.pairwise(cyc_b)), default=math.nan)
    cyc_a = _phase_cycles(t, hip, speed, ts, te, 2 * math.pi / period_after, level_a) if pa.size else []
    final = cyc_a[-1][1] if cyc_a else None
    n_settle = 0 if cyc_a else -1  # -1: no complete cycle after the step
    for _, c in cyc_a:
        if orbit_distance(c, final) <= exp.settle_tol_rad:
            break
        n_settle += 1
    first_amp = float(np.ptp(cyc_a[0][1][:, 0])) if cyc_a else math.nan
    steady_amp = float(np.ptp(final[:, 0])) if final is not None else math.nan

    rg_t, rg_vf = rg.t, rg.V_F
    rg_p = periods(rg_t, rg_vf, t_from=rg_t[-1] / 2)
    rgs = trace.rg(0)
    lag = phase_lag(t, rgs[:, 0], rgs[:, 2], t_from=ts / 2)
    lay = trace.layers[before, 0]
    return {
        "rg_period_s": float(rg_p.mean()) if rg_p.size else math.nan,
        "antiphase_lag_cycles": float(lag),
        "hip_min_rad": float(hip[before].min()),
        "hip_max_rad": float(hip[before].max()),
        "period_before_s": period_before,
        "period_after_s": period_after,
        "orbit_repeatability_rad": float(rep),
        "cycles_to_settle_after_step": int(n_settle),
        "first_swing_amplitude_after_step_rad": first_amp,
        "steady_amplitude_after_step_rad": steady_amp,
        "larger_first_swing_after_step": bool(first_amp > steady_amp + exp.settle_tol_rad),
        "flexor_mn_peak": float(lay[:, 2].max()),
        "extensor_mn_peak": float(lay[:, 3].max()),
        "knee_min_rad": float(trace.joint("R_knee")[before].min()),
        "knee_max_rad": float(trace.joint("R_knee")[before].max()),
    }


# ---------------------------------------------------------------------------------------------------------------
def write_outputs(result: HipSwingResult, out: str | Path) -> list[Path]:
    """Write ``metrics.json`` and fig5–fig9 (PNG) into ``out``; returns the written paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(
        json.dumps({"experiment": asdict(result.experiment), "metrics": result.metrics}, indent=2) + "\n"
    )
    from . import figures  # matplotlib is an optional dependency: imported only here

    paths = figures.hip_swing_figures(result, out)
    return [out / "metrics.json", *paths]
