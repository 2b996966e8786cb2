"""The seed paper's experiment, claim by claim (``nms-gym reproduce``; issue 12: HipSwing-v1).

Each test holds one of the paper's statements against the measured metric, with the band the README states; the v0
network's tests pin what the README says v0 does *not* reproduce.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from nms_gym.studies.paper import HipSwingExperiment, run_hip_swing

SHORT = {"cycle_duration": 20.0, "duration": 40.0, "step_time": 20.0, "probe_duration": 16.0}
"""A shortened schedule (every orbit has settled within 10 s): 20 s limit cycle, step at 20 s of 40, 16 s probes."""


@pytest.fixture(scope="module")
def v1():
    """The default experiment (network hip_swing_v1, σs 12 → 10) on the shortened schedule."""
    return run_hip_swing(HipSwingExperiment(**SHORT))


@pytest.fixture(scope="module")
def v0():
    """The v0 network with v0's schedule (σs 10 → 8)."""
    return run_hip_swing(HipSwingExperiment(network="hip_swing", sigma_s_before=10.0, sigma_s_after=8.0, **SHORT))


def test_no_ground_interaction(v1):
    """'trunk was fixed ... so it will not fall, interact with ground'."""
    assert v1.metrics["ground_contact_max_force_n"] == 0.0
    assert np.all(v1.trace.x[:, 0:3] == (0.0, 1.0, 0.0)) and np.all(v1.cycle.x[:, 0:3] == (0.0, 1.0, 0.0))


def test_sensory_neurons_softly_limit_the_swing(v1):
    """'SN ... inhibit MN thus preventing their turning above desired values': ±(0.45 … 0.55) rad with the SN,
    beyond ±0.6 rad without them, and each end moved ≤ 0.05 rad by a 20 % stronger PF → MN drive."""
    m = v1.metrics
    assert -0.55 <= m["hip_min_rad"] <= -0.45 and 0.45 <= m["hip_max_rad"] <= 0.55
    assert m["hip_min_no_sn_rad"] < -0.6 and m["hip_max_no_sn_rad"] > 0.6
    assert abs(m["hip_min_strong_drive_rad"] - m["hip_min_rad"]) <= 0.05
    assert abs(m["hip_max_strong_drive_rad"] - m["hip_max_rad"]) <= 0.05
    assert m["orbit_repeatability_rad"] <= 5e-3  # a stable limit cycle


def test_extension_end_meets_the_passive_joint_limit(v1):
    """'Change of speed on minimum ... angles happens because of physical joint limitation on minimum angle'."""
    m = v1.metrics
    assert m["hip_passive_limit_min_rad"] == pytest.approx(math.radians(-30.0))
    assert abs(m["hip_min_rad"] - m["hip_passive_limit_min_rad"]) <= 0.01


def test_theta_mlr_is_the_flexion_extension_balance(v1):
    """θ_MLR = +2 vs −2: the flexor PF's duty cycle rises, the extensor's falls, the mean hip flexes by ≥ 0.1 rad."""
    m = v1.metrics
    assert m["pf_duty_flexor_theta_plus"] > m["pf_duty_flexor_theta_minus"] + 0.2
    assert m["pf_duty_extensor_theta_plus"] < m["pf_duty_extensor_theta_minus"] - 0.2
    assert m["theta_mlr_mean_hip_shift_rad"] >= 0.1


def test_alpha_mlr_zero_keeps_the_rhythm_and_stops_the_movement(v1):
    """α_MLR = 0: PF = 0.5, the RG keeps its period, the hip stops; the MNs stay tonically co-active (measured)."""
    m = v1.metrics
    assert m["alpha_mlr_zero_rg_period_s"] == pytest.approx(m["rg_period_s"], rel=1e-3)
    assert m["alpha_mlr_zero_hip_ptp_rad"] < 1e-3
    assert m["alpha_mlr_zero_mn_flexor"] == pytest.approx(0.597, abs=0.005)
    assert m["alpha_mlr_zero_mn_extensor"] == pytest.approx(0.480, abs=0.005)


def test_speed_step_gives_one_larger_swing_then_a_new_orbit(v1):
    """'After speed change, joint produces one swing with higher amplitude and then stabilizes on second trajectory'
    (σs 12 → 10: the first swing exceeds both steady swings)."""
    m = v1.metrics
    assert m["period_before_s"] == pytest.approx(1.0005, rel=5e-3)  # the RG's periods: the body does not feed back
    assert m["period_after_s"] == pytest.approx(1.1540, rel=5e-3)
    assert m["steady_amplitude_before_step_rad"] == pytest.approx(1.043, abs=0.005)
    assert m["first_swing_amplitude_after_step_rad"] == pytest.approx(1.056, abs=0.005)
    assert m["steady_amplitude_after_step_rad"] == pytest.approx(1.020, abs=0.005)
    assert m["larger_first_swing_after_step"] is True
    assert 0 <= m["cycles_to_settle_after_step"] <= 12


def test_rg_antiphase_open_loop_period_and_driven_muscles(v1):
    m = v1.metrics
    assert m["antiphase_lag_cycles"] == pytest.approx(0.5, abs=0.01)
    assert m["rg_period_s"] == pytest.approx(1.1539, rel=5e-3)
    rg = v1.cycle.rg(0)
    np.testing.assert_array_equal(rg[:, 0], -rg[:, 2])  # mirror drive keeps E the exact mirror of F
    u = v1.cycle.u
    assert u[:, 0].max() > 0.5 and u[:, 1].max() > 0.5 and np.all(u[:, 2:] == 0.0)
    assert m["flexor_mn_peak"] > m["extensor_mn_peak"]  # "flexor MN peaks are bigger" (Iliopsoas is weaker)


def test_v0_network_is_what_the_readme_says_it_is(v0):
    """v0 (kept for its published results): its toe strikes the ground, θ_MLR barely moves the mean hip, and the
    10 → 8 step decays onto the slower orbit (no larger swing)."""
    m = v0.metrics
    assert m["ground_contact_max_force_n"] > 100.0
    assert abs(m["theta_mlr_mean_hip_shift_rad"]) < 0.05
    assert m["pf_duty_flexor_theta_plus"] == pytest.approx(m["pf_duty_extensor_theta_plus"], abs=1e-9)  # both move
    assert m["larger_first_swing_after_step"] is False
    assert m["first_swing_amplitude_after_step_rad"] < m["steady_amplitude_before_step_rad"]


def test_reproduce_cli_writes_figures_and_metrics(tmp_path):
    from nms_gym.cli import main

    out = tmp_path / "repro"
    args = ["--duration", "6", "--step-time", "3", "--cycle-duration", "4", "--probe-duration", "4", "--no-progress"]
    assert main(["reproduce", "--out", str(out), *args]) == 0
    for name in ("fig5.png", "fig6.png", "fig7.png", "fig8.png", "fig9.png"):
        assert (out / name).stat().st_size > 10_000
    doc = json.loads((out / "metrics.json").read_text())
    required = {
        "ground_contact_max_force_n", "hip_min_no_sn_rad", "hip_max_no_sn_rad", "hip_min_strong_drive_rad",
        "hip_max_strong_drive_rad", "theta_mlr_mean_hip_shift_rad", "steady_amplitude_before_step_rad",
        "first_swing_amplitude_after_step_rad", "steady_amplitude_after_step_rad", "larger_first_swing_after_step",
        "hip_min_rad", "hip_max_rad", "period_before_s", "period_after_s", "cycles_to_settle_after_step",
    }  # fmt: skip
    assert required <= set(doc["metrics"])
    assert doc["experiment"]["network"] == "hip_swing_v1" and set(doc["probes"]) >= {"no_sn", "strong_drive"}
    assert main(["reproduce", "--out", str(out), "--step-time", "90", "--no-progress"]) == 2
    assert main(["reproduce", "--out", str(out), "--sigma-s", "-1", "--no-progress"]) == 2


def test_experiment_rejects_bad_settings():
    with pytest.raises(ValueError, match="network"):
        HipSwingExperiment(network="hip_swingg")
    with pytest.raises(ValueError, match="probe_duration"):
        HipSwingExperiment(probe_duration=0.0)
    with pytest.raises(ValueError, match="i_inj"):
        HipSwingExperiment(i_inj=math.nan)
