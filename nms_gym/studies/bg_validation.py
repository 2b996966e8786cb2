"""The validation experiment of the basal-ganglia circuit: ``run_bg_experiment(out_dir)`` (``nms-gym bg --out DIR``).

It writes into ``out_dir``:

* ``bg_rates.png`` — rates over time, healthy (dopamine 1) vs depleted (dopamine 0);
* ``bg_spectra.png`` — STN power spectra across dopamine levels;
* ``bg_beta_vs_dopamine.png`` — beta power and the loop's linear stability margin against dopamine;
* ``bg_dbs.png`` — 130-Hz STN stimulation switched on in the depleted state, spectra with 130-Hz and 20-Hz
  stimulation, beta suppression against stimulation amplitude;
* ``bg_selection.png`` — two-channel selection (GPi of the salient vs the other channel) across dopamine levels;
* ``bg_mlr.png`` — the GPi → MLR command (alpha_MLR, sigma_s) across dopamine levels and under stimulation;
* ``metrics.json`` — ``{"experiment": {settings}, "metrics": {numbers}}``.

Everything is deterministic (seeded); the defaults take about half a minute on one core.
"""

from __future__ import annotations

import itertools
import json
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..bg.analysis import (
    BETA_BAND,
    band_power,
    beta_bursts,
    beta_power,
    hopf_dopamine,
    oscillation_amplitude,
    oscillation_onset_dopamine,
    peak_frequency,
    selection_metrics,
    stn_spectrum,
)
from ..bg.circuit import BGCircuit, linear_stability, simulate_bg
from ..bg.mlr import mlr_command_from_gpi
from ..bg.params import DBS, BGParams, MLRMapParams

__all__ = ["BGExperiment", "benchmark_stepper", "run_bg_experiment"]


@dataclass(frozen=True)
class BGExperiment:
    """Settings of :func:`run_bg_experiment` (all times in s, rates in spikes/s)."""

    dopamine_levels: tuple[float, ...] = (1.0, 0.8, 0.6, 0.4, 0.2, 0.0)
    duration: float = 10.0
    t_start: float = 1.0
    dt: float = 0.0005
    seed: int = 0
    dbs_amplitude: float = 0.5
    dbs_frequency_hz: float = 130.0
    dbs_pulse_width_s: float = 60e-6
    dbs_low_frequency_hz: float = 20.0
    dbs_amplitudes: tuple[float, ...] = (0.05, 0.1, 0.2, 0.3, 0.5, 0.8, 1.0)
    dbs_switch_on: float = 3.0
    selection_salience: tuple[float, float] = (25.0, 20.0)
    selection_duration: float = 4.0
    mlr_steps: int = 400
    convergence_dts: tuple[float, ...] = (0.001, 0.0005, 0.0001)
    extra: dict[str, Any] = field(default_factory=dict)


def _key(d: float) -> str:
    return f"{d:.1f}"


def _mean_rates(t: np.ndarray, rates: dict[str, np.ndarray], t_start: float) -> dict[str, float]:
    w = t >= t_start
    return {k: float(np.mean(v[w])) for k, v in rates.items()}


def _kick(c0: float):
    def cortex(t: float) -> float:
        return c0 + 5.0 if 0.1 <= t < 0.12 else c0

    return cortex


def _mlr_run(params: BGParams, steps: int, seed: int, dbs: DBS | None, dt: float) -> np.ndarray:
    """Commands from the stepper's per-step GPi (channel 0) and its beta pattern (the pattern-sensitive readout),
    after a 1-s settling period: shape (steps, 4)."""
    circ = BGCircuit(params, n_envs=1, dt=dt, seed=seed, band=BETA_BAND)
    for _ in range(50):
        circ.step()
    if dbs is not None:
        circ.set_dbs(dbs)
        for _ in range(25):
            circ.step()
    gpi, beta = np.empty(steps), np.empty(steps)
    for k in range(steps):
        gpi[k] = circ.step()[0, 0]
        beta[k] = circ.gpi_beta_power[0, 0]
    return mlr_command_from_gpi(gpi, gpi_beta_power=beta)


def operating_point_study(
    dopamine: float = 0.1,
    amplitudes: Sequence[float] = (0.3, 0.6, 1.0),
    frequencies: Sequence[float] = (0.5, 1.0, 5.0, 20.0, 50.0, 80.0, 130.0, 185.0),
    seeds: Sequence[int] = (0, 1, 2),
    duration: float = 20.0,
    dt: float = 0.001,
) -> dict[str, Any]:
    """The DBS operating point (``nms_gym/DBS-v1``'s dopamine): beta power against healthy, its bursts, the
    movement input's desynchronisation, and the stimulation's frequency response (percent beta-power suppression,
    seeds paired, averaged over them)."""
    p = BGParams(dopamine=dopamine)

    def power(params: BGParams, dbs: DBS | None = None, movement: float | None = None) -> float:
        return float(np.mean([beta_power(*simulate_bg(params, duration, dt, dbs=dbs, seed=s, movement=movement))
                              for s in seeds]))  # fmt: skip

    off_runs = [simulate_bg(p, duration, dt, seed=s) for s in seeds]  # the unstimulated runs: beta and its bursts
    off = float(np.mean([beta_power(*run) for run in off_runs]))
    bursts = [beta_bursts(t, rates["STN"]) for t, rates in off_runs]
    return {
        "dopamine": dopamine,
        "beta_power": off,
        "beta_power_healthy": power(BGParams()),
        "envelope_cv": float(np.mean([b["envelope_cv"] for b in bursts])),
        "median_burst_s": float(np.mean([b["median_burst_s"] for b in bursts])),
        "movement_beta_reduction_percent": 100.0 * (1.0 - power(p, movement=1.0) / off),
        "suppression_percent": {
            f"{a:g}": {f"{f:g}": 100.0 * (1.0 - power(p, DBS(a, f)) / off) for f in frequencies} for a in amplitudes
        },
        "note": f"{len(seeds)} seeds x {duration:g} s at dt {dt * 1e3:g} ms; beta power from 1 s (Welch, 13-30 Hz)",
    }


def benchmark_stepper(
    n_envs_list: Sequence[int] = (1, 1024), dt: float = 0.0005, repeats: int = 20
) -> dict[str, float]:
    """µs per 20-ms :meth:`BGCircuit.step` (best of ``repeats`` timed batches) for each batch size."""
    out = {}
    for n in n_envs_list:
        circ = BGCircuit(BGParams(dopamine=0.3), n_envs=n, dt=dt)
        circ.step()
        calls = max(1, 2000 // n)
        best = math.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            for _ in range(calls):
                circ.step()
            best = min(best, (time.perf_counter() - t0) / calls)
        out[f"us_per_step_{n}_envs"] = best * 1e6
        out[f"us_per_env_step_{n}_envs"] = best * 1e6 / n
    return out


def _dopamine_sweep(exp: BGExperiment, base: BGParams, m: dict[str, Any]) -> tuple:
    """1. The dopamine sweep: spectra, beta, peaks, mean rates, noise-free amplitudes, linear margins, thresholds."""
    levels = tuple(exp.dopamine_levels)
    most_depleted = min(levels)
    runs, spectra = {}, {}
    beta, peaks, means, amp, margin, hopf_hz = {}, {}, {}, {}, {}, {}
    for d in levels:
        p = base.replace(dopamine=d)
        t, r = simulate_bg(p, exp.duration, exp.dt, seed=exp.seed)
        f, s = stn_spectrum(t, r, exp.t_start)
        runs[d], spectra[d] = (t, r), (f, s)
        k = _key(d)
        beta[k] = band_power(f, s)
        peaks[k] = peak_frequency(f, s)
        means[k] = _mean_rates(t, r, exp.t_start)
        tq, rq = simulate_bg(p.replace(noise_sd=0.0), 6.0, exp.dt, cortex=_kick(p.cortex_rate))
        amp[k] = oscillation_amplitude(tq, rq["STN"])
        ls = linear_stability(p)
        margin[k], hopf_hz[k] = ls.margin, ls.frequency_hz
    healthy = _key(max(levels))
    dep = _key(most_depleted)
    m["beta_power"] = beta
    m["beta_peak_hz"] = peaks[dep]
    m["peak_hz"] = peaks
    m["beta_ratio_depleted_to_healthy"] = beta[dep] / beta[healthy]
    order = [beta[_key(d)] for d in sorted(levels, reverse=True)]
    m["beta_monotone_in_dopamine"] = bool(all(b2 > b1 for b1, b2 in itertools.pairwise(order)))
    m["noise_free_amplitude_stn"] = amp
    m["linear_margin"] = margin
    m["linear_hopf_frequency_hz"] = hopf_hz
    m["mean_rates"] = means
    m["oscillation_threshold_dopamine_linear"] = hopf_dopamine(base)
    m["oscillation_threshold_dopamine_simulated"] = oscillation_onset_dopamine(base, dt=exp.dt)
    return runs, spectra, beta, means, healthy, dep


def _stimulation(exp: BGExperiment, base: BGParams, m: dict[str, Any], beta: dict, dep: str) -> tuple:
    """2. Deep-brain stimulation at the most depleted level: 130 Hz, the low frequency, amplitudes, switch-on."""
    most_depleted = min(exp.dopamine_levels)
    pdep = base.replace(dopamine=most_depleted)
    stim = DBS(exp.dbs_amplitude, exp.dbs_frequency_hz, exp.dbs_pulse_width_s)
    t, r = simulate_bg(pdep, exp.duration, exp.dt, dbs=stim, seed=exp.seed)
    f_dbs, s_dbs = stn_spectrum(t, r, exp.t_start)
    m["beta_power_dbs"] = band_power(f_dbs, s_dbs)
    m["dbs_suppression_percent"] = 100.0 * (1.0 - m["beta_power_dbs"] / beta[dep])
    m["mean_rates_dbs"] = _mean_rates(t, r, exp.t_start)
    low = DBS(exp.dbs_amplitude, exp.dbs_low_frequency_hz, exp.dbs_pulse_width_s)
    t, r = simulate_bg(pdep, exp.duration, exp.dt, dbs=low, seed=exp.seed)
    f_low, s_low = stn_spectrum(t, r, exp.t_start)
    m["beta_power_dbs_low_frequency"] = band_power(f_low, s_low)
    m["peak_hz_dbs_low_frequency"] = peak_frequency(f_low, s_low)
    sweep = {"130": {}, "20": {}}
    for a in exp.dbs_amplitudes:
        for fr, key in ((exp.dbs_frequency_hz, "130"), (exp.dbs_low_frequency_hz, "20")):
            t, r = simulate_bg(pdep, exp.duration, exp.dt, dbs=DBS(a, fr, exp.dbs_pulse_width_s), seed=exp.seed)
            fq, sq = stn_spectrum(t, r, exp.t_start)
            sweep[key][f"{a:g}"] = 100.0 * (1.0 - band_power(fq, sq) / beta[dep])
    m["dbs_suppression_percent_by_amplitude"] = sweep
    switch = DBS(exp.dbs_amplitude, exp.dbs_frequency_hz, exp.dbs_pulse_width_s, onset_s=exp.dbs_switch_on)
    t_sw, r_sw = simulate_bg(pdep, 2.0 * exp.dbs_switch_on, exp.dt, dbs=switch, seed=exp.seed)
    before = t_sw < exp.dbs_switch_on
    after = t_sw >= exp.dbs_switch_on + 1.0
    f_b, s_b = stn_spectrum(t_sw[before], {"STN": r_sw["STN"][before]}, exp.t_start)
    f_a, s_a = stn_spectrum(t_sw[after], {"STN": r_sw["STN"][after]}, exp.dbs_switch_on + 1.0)
    m["dbs_switch_on"] = {
        "beta_power_before": band_power(f_b, s_b),
        "beta_power_after": band_power(f_a, s_a),
        "note": f"beta power over [{exp.t_start:g}, {exp.dbs_switch_on:g}) s (off) and from 1 s after switch-on (on)",
    }
    return pdep, stim, t_sw, r_sw, f_dbs, s_dbs, f_low, s_low


def _selection(exp: BGExperiment, base: BGParams, m: dict[str, Any], means: dict, healthy: str, dep: str) -> dict:
    """3. Two-channel selection across dopamine levels and saliences; the rate changes; the DBS operating point."""
    levels = tuple(exp.dopamine_levels)
    most_depleted = min(levels)
    sal = np.array(exp.selection_salience, dtype=np.float64)
    if base.n_channels != 2:
        raise ValueError(f"params.n_channels: the selection experiment uses 2 channels, got {base.n_channels}")
    sel, sel_runs = {}, {}
    for d in levels:
        p = base.replace(dopamine=d)
        t, r = simulate_bg(p, exp.selection_duration, exp.dt, cortex=sal, seed=exp.seed)
        sel[_key(d)] = selection_metrics(t, r)
        step = np.where(np.arange(round(exp.selection_duration / exp.dt) + 1) * exp.dt < 1.0, 0.0, 1.0)
        cx = base.cortex_rate + step[:, None] * (sal - base.cortex_rate)[None, :]
        sel_runs[d] = simulate_bg(p, exp.selection_duration, exp.dt, cortex=cx, seed=exp.seed)
    m["selection"] = sel
    m["selection_correct"] = bool(sel[healthy]["gpi_selected"] < sel[healthy]["gpi_other"])
    m["selection_correct_by_dopamine"] = {k: bool(v["gpi_selected"] < v["gpi_other"]) for k, v in sel.items()}
    contrast = {}
    for s_hi in (22.0, 25.0, 30.0):
        for d in (max(levels), most_depleted):
            run = simulate_bg(base.replace(dopamine=d), exp.selection_duration, exp.dt, cortex=[s_hi, base.cortex_rate],
                              seed=exp.seed)  # fmt: skip
            contrast.setdefault(f"{s_hi:g}", {})[_key(d)] = selection_metrics(*run)["contrast"]
    m["selection_contrast_by_salience"] = contrast
    m["rate_change_percent_depleted"] = {
        x: 100.0 * (means[dep][x] / means[healthy][x] - 1.0) for x in ("STN", "GPe", "GPi")
    }  # fmt: skip
    m["operating_point"] = operating_point_study()
    return sel_runs


def _mlr_commands(exp: BGExperiment, base: BGParams, m: dict[str, Any], pdep: BGParams, stim: DBS) -> dict:
    """4. The GPi -> MLR command across dopamine levels and under stimulation."""
    levels = tuple(exp.dopamine_levels)
    mlr, mlr_cmds = {}, {}
    for d in levels:
        cmd = _mlr_run(base.replace(dopamine=d), exp.mlr_steps, exp.seed, None, exp.dt)
        mlr_cmds[_key(d)] = cmd
        mlr[_key(d)] = {
            "mean": cmd.mean(axis=0).tolist(),
            "sd": cmd.std(axis=0).tolist(),
        }
    cmd = _mlr_run(pdep, exp.mlr_steps, exp.seed, stim, exp.dt)
    mlr_cmds["dbs"] = cmd
    mlr["depleted_dbs"] = {"mean": cmd.mean(axis=0).tolist(), "sd": cmd.std(axis=0).tolist()}
    m["mlr_command"] = mlr
    m["mlr_command_order"] = ["i_inj", "sigma_s", "alpha_MLR", "theta_MLR"]
    return mlr_cmds


def _step_convergence(exp: BGExperiment, pdep: BGParams, m: dict[str, Any]) -> None:
    """5. Integration-step convergence of the noise-free limit cycle at the most depleted level."""
    conv = {}
    for dt in exp.convergence_dts:
        t, r = simulate_bg(pdep.replace(noise_sd=0.0), 6.0, dt, cortex=_kick(pdep.cortex_rate))
        fq, sq = stn_spectrum(t, r, 2.0)
        conv[f"{dt * 1e3:g} ms"] = {
            "stn_amplitude": oscillation_amplitude(t, r["STN"]),
            "beta_power": band_power(fq, sq),
            "peak_hz": peak_frequency(fq, sq),
        }
    m["dt_convergence"] = conv


def run_bg_experiment(
    out_dir: str | Path, experiment: BGExperiment | None = None, params: BGParams | None = None, benchmark: bool = False
) -> dict[str, Any]:
    """Run the validation experiment, write the figures and ``metrics.json`` into ``out_dir``, return the metrics.

    Args:
        out_dir: output folder (created).
        experiment: settings; None = :class:`BGExperiment` defaults.
        params: circuit constants (their ``dopamine`` is replaced by the levels of the sweep); None = defaults.
        benchmark: also time the stepper (machine-dependent numbers, under ``metrics["speed"]``).

    Returns:
        ``{"experiment": {...}, "metrics": {...}}`` as written to ``metrics.json``; ``metrics`` has ``beta_peak_hz``
        (at the most depleted level), ``beta_power`` (dopamine level as "1.0", "0.8", … → STN beta power,
        (spikes/s)²), ``beta_power_dbs`` (most depleted level with 130-Hz DBS), ``selection_correct`` (healthy
        two-channel selection), and the numbers behind every figure.
    """
    exp = BGExperiment() if experiment is None else experiment
    base = BGParams() if params is None else params
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    m: dict[str, Any] = {}
    runs, spectra, beta, means, healthy, dep = _dopamine_sweep(exp, base, m)
    pdep, stim, t_sw, r_sw, f_dbs, s_dbs, f_low, s_low = _stimulation(exp, base, m, beta, dep)
    sel_runs = _selection(exp, base, m, means, healthy, dep)
    mlr_cmds = _mlr_commands(exp, base, m, pdep, stim)
    _step_convergence(exp, pdep, m)
    if benchmark:
        m["speed"] = benchmark_stepper(dt=exp.dt)

    settings = asdict(exp)
    settings.pop("extra")
    settings.update(exp.extra)
    settings["beta_band_hz"] = list(BETA_BAND)
    settings["spectrum"] = "Welch, Hann, 1-s segments, 50 % overlap, channel-mean STN somatic rate after t_start"
    settings["params"] = asdict(base)
    settings["mlr_map"] = asdict(MLRMapParams.default())
    result = {"experiment": settings, "metrics": m}
    (out / "metrics.json").write_text(json.dumps(_jsonable(result), indent=2) + "\n")
    _figures(out, exp, runs, spectra, m, t_sw, r_sw, f_dbs, s_dbs, f_low, s_low, sel_runs, mlr_cmds)
    return _jsonable(result)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


# ----------------------------------------------------------------------------------------------------------------------
def _fig_rates(colors, hi, lo, new_figure, runs) -> Any:
    """The figure bg_rates.png: rates over time, healthy vs depleted."""
    fig, axes = new_figure(3, 2, figsize=(10, 7), sharex=True)
    for col, d in enumerate((hi, lo)):
        t, r = runs[d]
        w = (t >= 2.0) & (t <= 3.0)
        for row, names in enumerate((("STN", "GPe"), ("GPi", "Thal"), ("D1", "D2"))):
            ax = axes[row, col]
            for nm in names:
                ax.plot(t[w], r[nm][w, 0], color=colors[nm], lw=1.0, label=nm)
            ax.set_ylabel("rate (spikes/s)")
            ax.legend(loc="upper right", fontsize=7, frameon=False, ncol=2)
            ax.grid(alpha=0.3)
        axes[0, col].set_title(f"dopamine {d:g}" + (" (healthy)" if d == 1.0 else " (depleted)"))
        axes[2, col].set_xlabel("time (s)")
    return fig


def _fig_spectra(levels, new_figure, spectra) -> Any:
    """The figure bg_spectra.png: spectra across dopamine."""
    fig, ax = new_figure(figsize=(7, 4))
    import matplotlib

    cmap = matplotlib.colormaps["viridis"]
    for j, d in enumerate(levels):
        f, s = spectra[d]
        w = (f >= 1) & (f <= 100)
        ax.semilogy(f[w], s[w], color=cmap(j / max(1, len(levels) - 1)), lw=1.2, label=f"dopamine {d:g}")
    ax.axvspan(*BETA_BAND, color="tab:orange", alpha=0.12, label="beta 13–30 Hz")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("STN PSD ((spikes/s)²/Hz)")
    ax.set_title("STN power spectra across dopamine levels")
    ax.legend(fontsize=7, frameon=False)
    ax.grid(alpha=0.3, which="both")
    return fig


def _fig_beta_vs_dopamine(levels, m, new_figure) -> Any:
    """The figure bg_beta_vs_dopamine.png: beta power vs dopamine."""
    fig, ax = new_figure(figsize=(7, 4))
    ds = np.array(levels)
    bp = np.array([m["beta_power"][_key(d)] for d in levels])
    ax.semilogy(ds, bp, "o-", color="tab:red", label="STN beta power (noisy runs)")
    ax.set_xlabel("dopamine (1 = healthy)")
    ax.set_ylabel("beta power ((spikes/s)²)", color="tab:red")
    thr = m["oscillation_threshold_dopamine_linear"]
    if thr is not None and math.isfinite(thr):
        ax.axvline(thr, color="k", ls="--", lw=1, label=f"oscillation threshold (linear) {thr:.3f}")
    ax2 = ax.twinx()
    ax2.plot(ds, [m["linear_margin"][_key(d)] for d in levels], "s:", color="tab:blue", label="loop margin K/K_crit")
    ax2.axhline(1.0, color="tab:blue", lw=0.8, alpha=0.5)
    ax2.set_ylabel("linear loop margin", color="tab:blue")
    ax.legend(loc="upper right", fontsize=7, frameon=False)
    ax2.legend(loc="center right", fontsize=7, frameon=False)
    ax.set_title("Beta power rises as dopamine falls")
    ax.grid(alpha=0.3)
    return fig


def _fig_dbs(exp, f_dbs, f_low, lo, m, new_figure, r_sw, s_dbs, s_low, spectra, t_sw) -> Any:
    """The figure bg_dbs.png: DBS."""
    fig, axes = new_figure(1, 3, figsize=(13, 3.8))
    w = (t_sw >= exp.dbs_switch_on - 1.0) & (t_sw <= exp.dbs_switch_on + 1.0)
    axes[0].plot(t_sw[w], r_sw["STN"][w, 0], color="tab:red", lw=0.8, label="STN (soma)")
    axes[0].plot(t_sw[w], r_sw["GPi"][w, 0], color="tab:purple", lw=0.8, label="GPi")
    axes[0].axvline(exp.dbs_switch_on, color="k", ls="--", lw=1)
    axes[0].set_title(f"{exp.dbs_frequency_hz:g}-Hz DBS on at {exp.dbs_switch_on:g} s (dopamine {lo:g})")
    axes[0].set_xlabel("time (s)")
    axes[0].set_ylabel("rate (spikes/s)")
    axes[0].legend(fontsize=7, frameon=False)
    f0, s0 = spectra[lo]
    for f, s, lab, c in (
        (f0, s0, "no DBS", "k"),
        (f_dbs, s_dbs, f"{exp.dbs_frequency_hz:g} Hz", "tab:green"),
        (f_low, s_low, f"{exp.dbs_low_frequency_hz:g} Hz", "tab:orange"),
    ):
        ww = (f >= 1) & (f <= 150)
        axes[1].semilogy(f[ww], s[ww], color=c, lw=1.1, label=lab)
    axes[1].axvspan(*BETA_BAND, color="tab:orange", alpha=0.12)
    axes[1].set_xlabel("frequency (Hz)")
    axes[1].set_ylabel("STN PSD ((spikes/s)²/Hz)")
    axes[1].set_title(f"STN spectra, DBS amplitude {exp.dbs_amplitude:g}")
    axes[1].legend(fontsize=7, frameon=False)
    for key, c in (("130", "tab:green"), ("20", "tab:orange")):
        sw = m["dbs_suppression_percent_by_amplitude"][key]
        axes[2].plot([float(a) for a in sw], list(sw.values()), "o-", color=c, label=f"{key} Hz")
    axes[2].axhline(50.0, color="k", ls=":", lw=1)
    axes[2].axhline(0.0, color="k", lw=0.6)
    axes[2].set_xlabel("DBS amplitude (activated fraction)")
    axes[2].set_ylabel("beta suppression (%)")
    axes[2].set_title("Suppression against amplitude")
    axes[2].legend(fontsize=7, frameon=False)
    for ax in axes:
        ax.grid(alpha=0.3)
    return fig


def _fig_selection(hi, levels, lo, m, new_figure, sel_runs) -> Any:
    """The figure bg_selection.png: selection."""
    shown = [d for d in levels if d in (hi, 0.6, 0.4, lo)] or levels
    fig, axes = new_figure(1, len(shown) + 1, figsize=(3.3 * (len(shown) + 1), 3.6))
    for ax, d in zip(axes, shown, strict=False):
        t, r = sel_runs[d]
        ax.plot(t, r["GPi"][:, 0], color="tab:red", lw=0.9, label="GPi, salient channel")
        ax.plot(t, r["GPi"][:, 1], color="tab:blue", lw=0.9, label="GPi, other channel")
        ax.axvline(1.0, color="k", ls="--", lw=0.8)
        ax.set_title(f"dopamine {d:g}")
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("GPi rate (spikes/s)")
    axes[0].legend(fontsize=6, frameon=False)
    ax = axes[-1]
    ax.plot(levels, [m["selection"][_key(d)]["contrast"] for d in levels], "o-", color="k")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("dopamine")
    ax.set_ylabel("GPi_other − GPi_salient (spikes/s)")
    ax.set_title("Selection contrast")
    ax.grid(alpha=0.3)
    return fig


def _fig_mlr(exp, levels, lo, mlr_cmds, new_figure) -> Any:
    """The figure bg_mlr.png: MLR map."""
    fig, axes = new_figure(1, 2, figsize=(10, 3.6))
    keys = [_key(d) for d in levels]
    for ax, (lab, idx) in zip(axes, (("alpha_MLR (PF gain)", 2), ("sigma_s (RG frequency knob)", 1)), strict=True):
        mean = [np.mean(mlr_cmds[k][:, idx]) for k in keys]
        sd = [np.std(mlr_cmds[k][:, idx]) for k in keys]
        ax.errorbar(levels, mean, yerr=sd, fmt="o-", color="k", capsize=3, label="mean ± sd over 20-ms steps")
        dbs_mean = np.mean(mlr_cmds["dbs"][:, idx])
        dbs_sd = np.std(mlr_cmds["dbs"][:, idx])
        ax.errorbar([lo - 0.03], [dbs_mean], yerr=[dbs_sd], fmt="s", color="tab:green", capsize=3,
                    label=f"dopamine {lo:g} + {exp.dbs_frequency_hz:g}-Hz DBS")  # fmt: skip
        ax.set_xlabel("dopamine")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, frameon=False)
    axes[0].set_title("GPi → MLR: movement amplitude command")
    axes[1].set_title("GPi → MLR: rhythm command")
    return fig


def _figures(out, exp, runs, spectra, m, t_sw, r_sw, f_dbs, s_dbs, f_low, s_low, sel_runs, mlr_cmds) -> list[Path]:
    from .plotting import new_figure

    levels = sorted(exp.dopamine_levels, reverse=True)
    hi, lo = levels[0], levels[-1]
    colors = {
        "STN": "tab:red",
        "GPe": "tab:blue",
        "GPi": "tab:purple",
        "D1": "tab:green",
        "D2": "tab:olive",
        "Thal": "tab:gray",
    }
    paths = []

    def save(fig, name):
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=120)
        paths.append(path)

    save(_fig_rates(colors=colors, hi=hi, lo=lo, new_figure=new_figure, runs=runs), "bg_rates.png")
    save(_fig_spectra(levels=levels, new_figure=new_figure, spectra=spectra), "bg_spectra.png")
    save(_fig_beta_vs_dopamine(levels=levels, m=m, new_figure=new_figure), "bg_beta_vs_dopamine.png")
    save(
        _fig_dbs(
            exp=exp,
            f_dbs=f_dbs,
            f_low=f_low,
            lo=lo,
            m=m,
            new_figure=new_figure,
            r_sw=r_sw,
            s_dbs=s_dbs,
            s_low=s_low,
            spectra=spectra,
            t_sw=t_sw,
        ),
        "bg_dbs.png",
    )
    save(_fig_selection(hi=hi, levels=levels, lo=lo, m=m, new_figure=new_figure, sel_runs=sel_runs), "bg_selection.png")
    save(_fig_mlr(exp=exp, levels=levels, lo=lo, mlr_cmds=mlr_cmds, new_figure=new_figure), "bg_mlr.png")
    return paths
