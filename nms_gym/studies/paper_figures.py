"""Figures of the seed paper's experiment (Figs. 5–9), drawn with matplotlib (the ``plot`` extra)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..signals import cycles
from .plotting import new_figure

F_COLOR = "tab:red"  # flexor half-centre / Iliopsoas
E_COLOR = "tab:blue"  # extensor half-centre / Glutei


def _fe(ax, t, f, e, ylabel, f_label="F", e_label="E"):
    ax.plot(t, f, color=F_COLOR, lw=1.2, label=f_label)
    ax.plot(t, e, color=E_COLOR, lw=1.2, label=e_label)
    ax.set_ylabel(ylabel)
    ax.legend(loc="upper right", fontsize=7, ncol=2, frameon=False)
    ax.grid(alpha=0.3)


def hip_swing_figures(result: Any, out: Path) -> list[Path]:
    """Write fig5.png … fig9.png of a :class:`nms_gym.studies.paper.HipSwingResult` into ``out`` (this module does not
    import the experiment's: the dependency runs one way, reproduce → figures)."""
    exp, cyc, tr, rg = result.experiment, result.cycle, result.trace, result.rg_open_loop
    m = result.metrics
    paths = []
    # the settled periods (fall back to 1 s on runs too short to have measured them)
    pc = m["period_s"] if np.isfinite(m["period_s"]) else 1.0
    pb = m["period_before_s"] if np.isfinite(m["period_before_s"]) else 1.0
    pa = m["period_after_s"] if np.isfinite(m["period_after_s"]) else 1.0

    # Fig. 5: RG half-centres with no input
    fig, ax = new_figure(figsize=(7, 3))
    w = rg.t <= min(rg.t[-1], 8.0)
    _fe(ax, rg.t[w], rg.V_F[w], rg.V_E[w], "membrane potential V (1)")
    ax.set_xlabel("time (s)")
    ax.set_title(f"Fig. 5 — rhythm generator with no input (σs = {exp.sigma_s:g})")
    fig.tight_layout()
    paths.append(_save(fig, out / "fig5.png"))

    # Fig. 6: a settled window of the limit-cycle run
    t = cyc.t
    hip = cyc.joint("R_hip")
    hipd = cyc.joint_speed("R_hip")
    lay = cyc.layers[:, 0]
    t0 = max(t[-1] / 2, t[-1] - 6.0)
    w = (t >= t0) & (t <= t0 + 4.0)
    fig, axs = new_figure(6, 1, figsize=(7, 10), sharex=True)
    _fe(axs[0], t[w], lay[w, 0], lay[w, 1], "PF (1)")
    _fe(axs[1], t[w], lay[w, 2], lay[w, 3], "MN (1)")
    _fe(axs[2], t[w], lay[w, 4], lay[w, 5], "SN (1)")
    axs[3].plot(t[w], hip[w], color="k", lw=1.2)
    for level in (0.5, -0.5):
        axs[3].axhline(level, color="grey", ls=":", lw=0.8)
    axs[3].axhline(m["hip_passive_limit_min_rad"], color="tab:purple", ls="--", lw=0.8, label="−30° passive limit")
    axs[3].legend(loc="upper right", fontsize=7, frameon=False)
    axs[3].set_ylabel("hip angle (rad)")
    axs[3].grid(alpha=0.3)
    _fe(
        axs[4], t[w], cyc.lce("R_Iliopsoas")[w], cyc.lce("R_Glutei")[w], "CE length (Lce/Lceopt)", "Iliopsoas", "Glutei"
    )
    _fe(axs[5], t[w], cyc.forces[w, 0], cyc.forces[w, 1], "muscle force (N)", "Iliopsoas", "Glutei")
    axs[5].set_xlabel("time (s)")
    axs[0].set_title(f"Fig. 6 — PF, MN, SN, hip angle, CE lengths and forces (settled, σs = {exp.sigma_s:g})")
    fig.tight_layout()
    paths.append(_save(fig, out / "fig6.png"))

    # Fig. 7: phase diagram of the settled cycle, with the no-SN probe's range for comparison
    w = t >= t[-1] - 3.0 * pc
    fig, ax = new_figure(figsize=(5, 4.5))
    ax.plot(hip[w], hipd[w], color="k", lw=1.0, label="SN on")
    ax.plot(hip[w][0], hipd[w][0], "o", color="tab:red", ms=4)
    for x in (m["hip_min_no_sn_rad"], m["hip_max_no_sn_rad"]):
        ax.axvline(x, color="tab:orange", ls=":", lw=1.0)
    ax.axvline(m["hip_passive_limit_min_rad"], color="tab:purple", ls="--", lw=0.8)
    ax.plot([], [], color="tab:orange", ls=":", label="range with SN off")
    ax.plot([], [], color="tab:purple", ls="--", label="−30° passive limit")
    ax.legend(fontsize=7, frameon=False, loc="upper left")
    ax.set_xlabel("hip angle (rad)")
    ax.set_ylabel("hip angular velocity (rad/s)")
    ax.set_title("Fig. 7 — hip phase diagram (3 settled cycles, overlaid)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(_save(fig, out / "fig7.png"))

    # the speed-step run
    t = tr.t
    ts = exp.step_time
    hip = tr.joint("R_hip")
    hipd = tr.joint_speed("R_hip")
    lay = tr.layers[:, 0]
    rgs = tr.rg(0)

    # Fig. 8: the σs step and its effect on every layer and the joint
    w = (t >= ts - 4.0) & (t <= min(exp.duration, ts + 8.0))
    sig = np.where(t < ts, exp.sigma_s_before, exp.sigma_s_after)
    fig, axs = new_figure(6, 1, figsize=(7, 10), sharex=True)
    axs[0].plot(t[w], sig[w], color="k", lw=1.2)
    axs[0].set_ylabel("σs (1)")
    axs[0].grid(alpha=0.3)
    _fe(axs[1], t[w], rgs[w, 0], rgs[w, 2], "RG V (1)")
    _fe(axs[2], t[w], lay[w, 0], lay[w, 1], "PF (1)")
    _fe(axs[3], t[w], lay[w, 2], lay[w, 3], "MN (1)")
    _fe(axs[4], t[w], lay[w, 4], lay[w, 5], "SN (1)")
    axs[5].plot(t[w], hip[w], color="k", lw=1.2)
    axs[5].set_ylabel("hip angle (rad)")
    axs[5].set_xlabel("time (s)")
    axs[5].grid(alpha=0.3)
    for ax in axs:
        ax.axvline(ts, color="grey", ls="--", lw=0.8)
    axs[0].set_title(f"Fig. 8 — σs stepped {exp.sigma_s_before:g} → {exp.sigma_s_after:g} at {ts:g} s")
    fig.tight_layout()
    paths.append(_save(fig, out / "fig8.png"))

    # Fig. 9: phase diagrams before (solid) and after (dashed): one settled cycle each, plus the transient
    fig, ax = new_figure(figsize=(5.5, 5))
    cb = [c for c in cycles(t, hip, level=float(hip[(t > ts / 2) & (t < ts)].mean()), t_from=ts / 2) if c[1] <= ts]
    ca = cycles(t, hip, level=float(hip[t > (ts + exp.duration) / 2].mean()), t_from=ts)
    cb = cb[-1] if cb else (ts - pb, ts)
    ca = ca[-1] if ca else (exp.duration - pa, exp.duration)
    wb = (t >= cb[0]) & (t <= cb[1])
    wa = (t >= ca[0]) & (t <= ca[1])
    wt = (t >= ts) & (t < ts + 2.5 * pa)
    ax.plot(hip[wt], hipd[wt], color="tab:orange", lw=0.8, alpha=0.7, label="transient after the step")
    ax.plot(hip[wb], hipd[wb], color="k", lw=1.4, ls="-", label=f"before (σs = {exp.sigma_s_before:g})")
    ax.plot(hip[wa], hipd[wa], color="tab:green", lw=1.6, ls=(0, (4, 2)), label=f"after (σs = {exp.sigma_s_after:g})")
    ax.set_xlabel("hip angle (rad)")
    ax.set_ylabel("hip angular velocity (rad/s)")
    ax.set_title("Fig. 9 — phase diagram before and after the step")
    ax.legend(fontsize=8, frameon=False, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(_save(fig, out / "fig9.png"))
    return paths


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    return path
