"""Walking: the network model's coupling synapses and foot-load sensors, the packaged walking network, fall
detection, gait metrics of a walk, pushes, and the ``nms-gym walk`` command."""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from nms_gym._config import ConfigError
from nms_gym.body import layout
from nms_gym.loop import ClosedLoop, LoopConfig
from nms_gym.loop.config import LoadSensor, Synapse
from nms_gym.studies.walking import (
    WALK_METRIC_NAMES,
    WalkExperiment,
    gait_reference,
    simulate_walk,
    walk_metrics,
)

# ----------------------------------------------------------------------------------------------------------------------
# the network model: synapses and load sensors, bad input
# ----------------------------------------------------------------------------------------------------------------------


def _two_hips(synapse_weights: dict | None = None) -> LoopConfig:
    """The v1 hip swing (held trunk, no ground) with a second, identical CPG on the left hip."""
    base = LoopConfig.packaged("hip_swing_v1")
    r = base.cpgs[0]
    left = dataclasses.replace(r, name="L_hip", joint="L_hip", flexors=("L_Iliopsoas",), extensors=("L_Glutei",))
    syn = tuple(Synapse(src, dst, w) for (src, dst), w in (synapse_weights or {}).items())
    return dataclasses.replace(base, cpgs=(r, left), synapses=syn)


def _phase_lag(a: np.ndarray, b: np.ndarray, dt: float) -> float:
    """Lag of b behind a as a fraction of a's period (0 .. 1), from rising zero crossings of the centred signals."""

    def rises(x):
        x = x - x.mean()
        i = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
        return i * dt

    ra, rb = rises(a), rises(b)
    period = np.median(np.diff(ra))
    lags = [((rb[rb >= t][0] - t) / period) % 1.0 for t in ra[:-1] if np.any(rb >= t)]
    return float(np.median(lags))


def _heel_strike_lag(run) -> float:
    """Median lag of the left heel strikes behind the right ones in a walk, as a fraction of the median stride."""
    from nms_gym.studies.walking import _events_after

    _, ev = _events_after(run)
    r, left = ev.right.heel_strikes, ev.left.heel_strikes
    stride = np.median(np.diff(r))
    return float(np.median([(left[left > t][0] - t) / stride for t in r[:-1] if np.any(left > t)]))


def test_mutual_inhibition_of_the_hip_flexors_puts_two_cpgs_in_anti_phase():
    """The left/right mechanism of walk.toml on the held body: two identical hip CPGs, the left one's start pulse 0.1 s
    after the right one's. Uncoupled they stay near in phase (measured lag 0.087 of a period over 20-30 s); with the
    flexor half-centres inhibiting each other (w = -2) they lock in anti-phase (0.498), whatever the start. (Two
    CPGs kicked at the same time stay identical either way: the symmetric state is invariant.)"""
    base = _two_hips()
    r, left = base.cpgs
    late_left = dataclasses.replace(left, params=left.params.replace(kick_onset=0.1))

    def lag(weight: float) -> tuple[float, object]:
        syn = {("R_hip.F", "L_hip.F"): weight, ("L_hip.F", "R_hip.F"): weight} if weight else None
        cfg = dataclasses.replace(_two_hips(syn), cpgs=(r, late_left))
        tr = ClosedLoop(cfg).simulate(30.0, sample_dt=0.005)
        late = tr.t >= 20.0
        return _phase_lag(tr.rg(0)[late, 0], tr.rg(1)[late, 0], 0.005), tr

    free, _ = lag(0.0)
    coupled, tr = lag(-2.0)
    assert free == pytest.approx(0.087, abs=0.03)
    assert coupled == pytest.approx(0.5, abs=0.03)
    for j in ("R_hip", "L_hip"):  # the coupled pair still swings
        assert np.ptp(tr.joint(j)[tr.t >= 20.0]) > 0.3
    same = ClosedLoop(_two_hips()).simulate(5.0)
    np.testing.assert_array_equal(same.joint("R_hip"), same.joint("L_hip"))


def test_the_walker_keeps_anti_phase_without_its_left_right_inhibition():
    """In walk.toml the start pulses set the initial anti-phase and the hip flexors' mutual inhibition (w = -2.725)
    couples the legs; with its weight set to 0 the walker still walks 30 s in anti-phase (the foot-load sensors
    hold a loaded leg's flexor half-centre off), but slower: 0.982 m/s against 1.179 (measured; the first routing's
    and walk_tuned_v2.json's walkers failed within 2.1 s without it)."""
    text = (Path(__file__).resolve().parents[1] / "nms_gym" / "loop" / "walk.toml").read_text()
    assert text.count("weight = -2.725") == 2
    path = Path(__import__("tempfile").mkdtemp()) / "walk_no_lr.toml"
    path.write_text(text.replace("weight = -2.725", "weight = 0.0"))
    from nms_gym.studies.walking import gait_under_aid

    speeds = []
    for net in ("walk", str(path)):
        run = simulate_walk(WalkExperiment(network=net, duration_s=30.0))
        m = walk_metrics(run)
        assert gait_under_aid(run, m), net
        assert _heel_strike_lag(run) == pytest.approx(0.5, abs=0.03), net
        speeds.append(m["speed_m_s"])
    assert speeds[0] == pytest.approx(1.179, abs=0.01) and speeds[1] == pytest.approx(0.982, abs=0.01)


def test_a_zero_weight_synapse_changes_nothing():
    plain = ClosedLoop(_two_hips()).simulate(2.0)
    zero = ClosedLoop(_two_hips({("R_hip.F", "L_hip.E"): 0.0})).simulate(2.0)
    np.testing.assert_array_equal(plain.y, zero.y)


def test_the_load_sensor_reads_the_foot_force_in_body_weights():
    """After an advance, ``state.load`` holds each CPG's foot vertical ground force / body weight at the last full
    evaluation (the last substep's second ROS2 stage, at the predictor state y + h k1: within 3 % of the force at the
    final state here); its delay line holds the same samples, 5 ms of them read back as the sensors' input."""
    loop = ClosedLoop(LoopConfig.packaged("walk"))
    st = loop.initial_state(1)
    cmd = loop.command_buffer(1)
    from nms_gym.loop.modifiers import LoopModifiers

    mods = LoopModifiers.neutral(1)
    loop.advance(st, cmd, mods, 300)
    grf = loop.body.dynamics(st.y[0, : layout.NSTATES], st.u[0]).grf
    bw = loop.body.params.body_weight
    assert bw == pytest.approx(75.0 * 9.81)
    for c, cpg in enumerate(loop.config.cpgs):
        want = grf[1 if cpg.load.foot == "R" else 4] / bw
        assert st.load[0, c] == pytest.approx(want, rel=0.03, abs=0.01)
    assert max(st.load[0]) > 0.1  # a foot is loaded
    # the newest sample of the delay line is the load at the last substep's first stage: close to the final one
    newest = st.lhist[0, :, (st.hpos[0] - 1) % st.lhist.shape[2]]
    np.testing.assert_allclose(newest, st.load[0], rtol=0.05, atol=0.01)
    assert loop.network.load_delay[0] == pytest.approx(5.0)  # 5 ms at 1 ms substeps


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Synapse("R_hip", "L_hip.F", -1.0), "synapse.source"),
        (lambda: Synapse("R_hip.F", "L_hip.X", -1.0), "synapse.target"),
        (lambda: Synapse("R_hip.F", "R_hip.F", -1.0), "onto itself"),
        (lambda: Synapse("R_hip.F", "L_hip.F", -1.0, slope_k=0.0), "slope_k"),
        (lambda: LoadSensor(mn_e=1.0), "no foot"),
        (lambda: _two_hips({("R_hip.F", "X_hip.F"): -1.0}), r"synapses\[0\].target: unknown CPG 'X_hip'"),
        (
            lambda: dataclasses.replace(LoopConfig.packaged("walk"), fixed_trunk=(0.0, 1.0, 0.0), aid=None),
            "initial_trunk",
        ),
        (lambda: WalkExperiment(aid=-0.1), "WalkExperiment.aid"),
        (lambda: WalkExperiment(duration_s=0.0), "WalkExperiment.duration_s"),
        (lambda: WalkExperiment(pushes=((1.0, 100.0, 0.0),)), r"pushes\[0\]"),
    ],
)
def test_bad_network_input_names_the_field(make, match):
    with pytest.raises((ConfigError, ValueError), match=match):
        make()


def test_a_muscle_driven_twice_is_an_error():
    cfg = LoopConfig.packaged("walk")
    knee = cfg.cpgs[1]
    twice = dataclasses.replace(knee, flexors=("R_Hamstrings", "R_Iliopsoas"))
    with pytest.raises(ConfigError, match=r"R_Iliopsoas is already driven by R_hip\.flexors"):
        dataclasses.replace(cfg, cpgs=(cfg.cpgs[0], twice, *cfg.cpgs[2:]))


def test_a_duplicate_synapse_and_an_unknown_key_are_errors(tmp_path):
    text = (Path(__file__).resolve().parents[1] / "nms_gym" / "loop" / "walk.toml").read_text()
    dup = text + '\n[[synapses]]\nsource = "R_hip.F"\ntarget = "L_hip.F"\nweight = -0.5\n'
    (tmp_path / "dup.toml").write_text(dup)
    with pytest.raises(ConfigError, match="listed twice"):
        LoopConfig.from_toml(tmp_path / "dup.toml")
    bad = text.replace('foot = "R"\nmn_e', 'foot = "R"\nmn_x = 1.0\nmn_e', 1)
    (tmp_path / "bad.toml").write_text(bad)
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['mn_x'\]"):
        LoopConfig.from_toml(tmp_path / "bad.toml")
    foot = text.replace('foot = "R"', 'foot = "right"', 1)
    (tmp_path / "foot.toml").write_text(foot)
    with pytest.raises(ConfigError, match="foot"):
        LoopConfig.from_toml(tmp_path / "foot.toml")


def test_walk_toml_drives_every_muscle_once_and_tags_every_value():
    cfg = LoopConfig.packaged("walk")
    driven = [m for c in cfg.cpgs for m in (*c.flexors, *c.extensors)]
    assert sorted(driven) == sorted(layout.MUSCLE_NAMES)
    assert {c.joint for c in cfg.cpgs} == set(layout.JOINT_NAMES)
    assert all(c.load.foot == c.name[0] for c in cfg.cpgs)
    # every number is tagged, except in the left leg's blocks, which mirror the right leg's (the file says so)
    text = (Path(__file__).resolve().parents[1] / "nms_gym" / "loop" / "walk.toml").read_text()
    tags = ("[seed", "[author", "[literature", "[tuned", "[design")
    mirror, checked = False, 0
    for line in text.splitlines():
        code = line.split("#", 1)[0].strip()
        if code in ("[[cpgs]]", "[[synapses]]"):
            mirror = False
        key, _, value = code.partition("=")
        key, value = key.strip(), value.strip()
        if key in ("name", "source") and value.startswith('"L_'):
            mirror = True
        if value and (value[0].isdigit() or value[0] in "-[.") and not value.startswith('["') and not mirror:
            assert any(tag in line for tag in tags), f"untagged value in walk.toml: {line}"
            checked += 1
    assert checked >= 40


# ----------------------------------------------------------------------------------------------------------------------
# the packaged walker
# ----------------------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def walk60():
    run = simulate_walk(WalkExperiment(duration_s=60.0))
    return run, walk_metrics(run)


def test_the_packaged_walker_walks_60_s_with_its_aid_and_meets_the_gait_targets(walk60):
    """A 60-s gait at the full aid that meets issue 14's gait targets — and that does not count as the legs walking
    (issue 23): the pitch stabiliser's 24.6 N m RMS is above the 5 N m a walk may take from it."""
    from nms_gym.studies.walking import aid_did_the_work, gait_under_aid, walks

    run, m = walk60
    assert not run.fell, run.fall_reason
    assert gait_under_aid(run, m) and not walks(run, m)
    assert aid_did_the_work(m) == ["pitch_moment_rms_n_m"]
    assert set(m) == set(WALK_METRIC_NAMES)
    assert m["n_strides"] >= 10
    # the legs alternate: the left heel strikes half a stride after the right
    assert _heel_strike_lag(run) == pytest.approx(0.5, abs=0.08)
    assert 0.9 < m["stride_time_s"] < 1.3
    assert m["speed_m_s"] > 0.7
    # the hip does not sag onto the harness (slack above 0.88 m): the legs carry the body
    assert run.x[run.t > 20.0, 1].mean() > 0.88
    # the walker's numbers (60 s, strides after 5 s: docs/walk/metrics.json; README "Walking" has them against the
    # targets)
    pins = {"speed_m_s": (1.1386, 0.005), "stride_time_s": (1.086, 0.005), "stride_length_m": (1.2365, 0.005),
            "hip_rom_deg": (48.36, 0.3), "knee_peak_flexion_deg": (52.87, 0.3), "double_support_pct": (24.42, 0.5),
            "swing_pct": (37.77, 0.5), "grf_first_peak_bw": (1.2714, 0.01), "grf_second_peak_bw": (1.079, 0.01),
            "corr_hip": (0.9654, 0.003), "corr_knee": (0.8046, 0.003), "corr_ankle": (0.6046, 0.01)}  # fmt: skip
    for k, (v, tol) in pins.items():
        assert m[k] == pytest.approx(v, abs=tol), k
    # issue 14's targets at the default aid and command, each met (README: the ones that are not, speed set by the
    # command and walking without the aid, are other runs)
    targets = {"speed_m_s": (1.0, 1.4), "stride_time_s": (1.0, 1.2), "stride_length_m": (1.1, 1.5),
               "hip_rom_deg": (35.0, 50.0), "knee_peak_flexion_deg": (50.0, 70.0), "double_support_pct": (15.0, 30.0),
               "grf_first_peak_bw": (1.0, 1.3), "grf_second_peak_bw": (1.0, 1.3), "corr_hip": (0.8, 1.0),
               "corr_knee": (0.8, 1.0), "corr_ankle": (0.5, 1.0)}  # fmt: skip
    for k, (lo, hi) in targets.items():
        assert lo <= m[k] <= hi, (k, m[k])
    # the aid (its guidance towards 1.1 m/s) takes some energy out and puts a little in
    assert -20.0 < m["aid_work_j_per_stride"] < -5.0 and m["aid_positive_work_j_per_stride"] < 4.0
    # what the aid's parts do and how the gait pushes off and lands (issue 23's honest measures; the walker as
    # measured, against humans: ankle 15-20 deg plantarflexed at toe-off, knee 0-5 deg at heel strike, GRF valley
    # 0.6-0.85 BW with the second peak at 65-90 % of stance — not met, reported)
    shares = {"harness_impulse_pct_bw": (1.10, 0.05), "guidance_impulse_n_s_per_stride": (-6.28, 0.2),
              "guidance_positive_work_j_per_stride": (3.59, 0.2), "pitch_moment_rms_n_m": (24.57, 0.3),
              "ankle_plantarflexion_toe_off_deg": (-3.89, 0.3), "knee_flexion_heel_strike_deg": (23.45, 0.3),
              "grf_valley_bw": (0.554, 0.01), "grf_second_peak_pct_stance": (58.2, 1.0)}  # fmt: skip
    for k, (v, tol) in shares.items():
        assert m[k] == pytest.approx(v, abs=tol), (k, m[k])
    assert math.isnan(m["stationarity_pct"])  # (a minute: no second and last minute to compare)


@pytest.mark.slow
def test_stationarity_tells_a_limit_cycle_from_a_slow_transient():
    """Over 200 s the walker at aid 0.7 keeps its speed, stride and hip ROM within 0.74 % from the second to the last
    minute (a limit cycle); at its default aid 1 the same 200 s end at 180 s (the slow transient of issue 23: a
    hamstrings CE length reaches 0), where no stationarity is defined."""
    steady = simulate_walk(WalkExperiment(duration_s=200.0, aid=0.7, sample_dt=0.01))
    m = walk_metrics(steady)
    assert not steady.fell and m["stationarity_pct"] == pytest.approx(0.742, abs=0.3)
    drifting = simulate_walk(WalkExperiment(duration_s=200.0, aid=1.0, sample_dt=0.01))
    assert drifting.fell and 175.0 < drifting.walked_s < 186.0, drifting.walked_s
    assert math.isnan(walk_metrics(drifting)["stationarity_pct"])


def test_without_aid_the_walker_falls_and_the_fall_is_reported():
    run = simulate_walk(WalkExperiment(duration_s=20.0, aid=0.0))
    assert run.fell
    assert run.walked_s < 20.0
    reason = run.fall_reason
    # named by its physical event (before the engine's fall check it read "left the muscle model's domain (CE length
    # of R_Hamstrings <= 0)", the consequence): the trunk tips back past 0.5 rad within half a second
    assert reason.startswith("trunk_toppled_backward at t = 0.4"), reason
    m = walk_metrics(run)
    assert m["fell"] == 1.0 and m["walked_s"] == run.walked_s and m["aid_level"] == 0.0


def test_a_push_changes_the_forward_momentum_by_its_impulse():
    base = simulate_walk(WalkExperiment(duration_s=1.0, sample_dt=0.001))
    pushed = simulate_walk(WalkExperiment(duration_s=1.0, sample_dt=0.001, pushes=((0.5, 100.0, 0.1),)))
    k = int(np.searchsorted(base.t, 0.5))
    np.testing.assert_array_equal(pushed.x[:k], base.x[:k])  # nothing changes before the push
    dv = pushed.x[k + 1, 9] - base.x[k + 1, 9]
    assert dv == pytest.approx(100.0 * 0.1 / 75.0, rel=0.1)


def test_the_packaged_gait_reference_is_result21s(walking_result21):
    sys.path.insert(0, str(Path(__file__).resolve().parent / "data"))
    try:
        import make_walk_reference
    finally:
        sys.path.pop(0)
    want = make_walk_reference.curves()
    got = gait_reference()
    for k in ("hip", "knee", "ankle"):
        np.testing.assert_allclose(got[k], want[k], atol=1e-6)
    # result21 in numbers: hip flexion peaks at +0.43 rad at heel strike, the knee flexes to -1.13 rad in swing
    assert got["hip"][0] == pytest.approx(0.432, abs=0.002)
    assert math.degrees(-got["knee"].min()) == pytest.approx(64.8, abs=0.2)


@pytest.mark.slow
def test_nms_gym_walk_writes_metrics_json_and_figures(tmp_path):
    from nms_gym.cli import main

    assert main(["walk", "--out", str(tmp_path), "--duration", "12", "--quick"]) == 0
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert set(doc) == {"experiment", "metrics"}
    assert doc["experiment"]["duration_s"] == 12.0
    for k in WALK_METRIC_NAMES:
        assert k in doc["metrics"]
    assert doc["metrics"]["walked_s"] == pytest.approx(12.0)
    for name in ("walk_chronophotograph", "walk_joint_angles", "walk_grf", "walk_excitations", "walk_hip_phase"):
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
    assert (tmp_path / "walk.gif").stat().st_size > 10_000


def test_nms_gym_walk_rejects_a_negative_aid(tmp_path, capsys):
    from nms_gym.cli import main

    assert main(["walk", "--out", str(tmp_path), "--aid", "-0.5", "--quick"]) == 2
    assert "nms-gym walk: error: --aid: expected a level in [0, 1]" in capsys.readouterr().err


def test_a_free_body_network_without_speeds_starts_at_rest_upright():
    cfg = dataclasses.replace(LoopConfig.packaged("walk"), initial_trunk=None, initial_speeds=None)
    x0 = ClosedLoop(cfg).initial_state(1).y[0]
    assert x0[1] == pytest.approx(0.9538)
    assert np.all(x0[layout.QDOT] == 0.0)


@pytest.mark.slow
def test_ros2f_on_the_walkers_own_trajectory_meets_the_bound_and_the_gait_does_not_depend_on_the_step():
    """Issue 14 item 1 on a walking trajectory of our own: the walking network from result21's first node, 0.3 s,
    against a 0.05 ms reference. Measured against 0.02 ms: 2 ms 0.015, 1 ms (the default) 0.0060, 0.5 ms 0.0019 rad
    (walk_tuned_v2.json's walker: 0.014 / 0.0039 / 0.0015; the first routing's walker, walk_tuned_v1.json: 0.021 /
    0.0079 / 0.0024, and with the friction's slope in W instead of its secant 0.067 / 0.029 / 0.0028;
    nms_gym.body.integrate). The gait itself is the same at 1 and 0.5 ms: 40-s metrics within 2 % (speed), 1 %
    (stride time) and 1.5 deg (hip ROM) of each other."""

    def joints(h: float) -> np.ndarray:
        cfg = dataclasses.replace(LoopConfig.packaged("walk"), substep=h)
        return ClosedLoop(cfg).simulate(0.3, sample_dt=0.01).y[:, 3:9]

    ref = joints(5e-5)
    err = {h: float(np.abs(joints(h) - ref).max()) for h in (0.002, 0.001, 0.0005)}
    assert err[0.001] <= 0.01, err  # the bound at the default step
    assert err[0.0005] < 0.003, err
    assert err[0.002] > 2 * err[0.001] > 2 * 2 * err[0.0005], err  # ~second order (ratios 3.6 and 2.6 measured)
    text = (Path(__file__).resolve().parents[1] / "nms_gym" / "loop" / "walk.toml").read_text()
    fine = Path(__import__("tempfile").mkdtemp()) / "walk_half_ms.toml"
    fine.write_text(text.replace("\nsubstep = 0.001 ", "\nsubstep = 0.0005"))
    assert LoopConfig.from_toml(fine).substep == 0.0005
    a, b = (walk_metrics(simulate_walk(WalkExperiment(network=n, duration_s=40.0))) for n in ("walk", str(fine)))
    assert b["walked_s"] == a["walked_s"] == 40.0
    assert b["speed_m_s"] == pytest.approx(a["speed_m_s"], rel=0.02)
    assert b["stride_time_s"] == pytest.approx(a["stride_time_s"], rel=0.01)
    assert b["hip_rom_deg"] == pytest.approx(a["hip_rom_deg"], abs=1.5)


def test_a_run_without_a_gait_is_not_walking_and_the_lowest_aid_is_searched_downwards():
    """alpha_MLR = 0 deletes the rhythm at pattern formation: the aided body does not fall (the pitch stabiliser and
    the harness hold it) but it does not walk either, and ``walks`` says so. The lowest aid that walks 20 s, of 1.0,
    0.9 and 0.2, is 0.9 (at 0.2 the walker falls within 1.9 s: measured, README)."""
    from nms_gym.studies.walking import gait_under_aid, lowest_aid, walks

    still = simulate_walk(WalkExperiment(duration_s=20.0, alpha_mlr=0.0))
    m = walk_metrics(still)
    assert not still.fell
    assert not walks(still, m) and not gait_under_aid(still, m)
    assert lowest_aid(WalkExperiment(), levels=(1.0, 0.9, 0.2), duration_s=20.0, criterion=gait_under_aid) == 0.9
    assert lowest_aid(WalkExperiment(), levels=(1.0, 0.9, 0.2), duration_s=20.0) is None  # the aid holds the trunk
    from nms_gym.studies.walking import AID_LEVELS

    assert AID_LEVELS[:3] == (1.0, 0.95, 0.9) and AID_LEVELS[-1] == 0.0 and len(AID_LEVELS) == 21  # steps of 0.05


def test_stepping_on_the_harness_is_not_walking():
    """The same strides with the hip 10 cm lower (below the harness's 0.88 m rest height on average: the harness
    carries part of the weight) are not walking; the packaged walker's own run is (hip 0.905 m)."""
    from nms_gym.studies.walking import gait_under_aid

    run = simulate_walk(WalkExperiment(duration_s=20.0))
    m = walk_metrics(run)
    assert gait_under_aid(run, m) and run.x[run.t >= 5.0, 1].mean() > 0.9
    low = run.x.copy()
    low[:, 1] -= 0.1
    assert not gait_under_aid(dataclasses.replace(run, x=low), m)


def test_walks_counts_a_run_only_if_the_legs_did_the_work():
    """Each of the four shares of the aid beyond its bound makes a gait not walking; within all four it walks."""
    from nms_gym.studies.walking import LEG_WORK_BOUNDS, aid_did_the_work, walks

    run = simulate_walk(WalkExperiment(duration_s=12.0))
    m = walk_metrics(run)
    within = {**m, **{k: 0.5 * v for k, v in LEG_WORK_BOUNDS.items()}}
    assert aid_did_the_work(within) == [] and walks(run, within)
    for k, bound in LEG_WORK_BOUNDS.items():
        assert aid_did_the_work({**within, k: 1.01 * bound}) == [k]
        assert not walks(run, {**within, k: 1.01 * bound}) and not walks(run, {**within, k: math.nan})
    assert m["guidance_impulse_n_s_per_stride"] < 0.0 < m["pitch_moment_rms_n_m"] - LEG_WORK_BOUNDS[
        "pitch_moment_rms_n_m"]  # (this run: the guidance brakes; the stabiliser holds the trunk)
