"""Tests of nms_gym.impairments: profiles, magnitudes, each impairment's effect, composition and determinism."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from nms_gym._config import ConfigError
from nms_gym.body.params import Gait2deParams
from nms_gym.impairments import (
    IMPAIRMENT_NAMES,
    IMPAIRMENTS,
    PROFILE_NAMES,
    SEVERITIES,
    SIGMA_S_FLOOR,
    Festination,
    Freezing,
    Hypokinesia,
    Impairment,
    ImpairmentTarget,
    Rigidity,
    SensorDelay,
    Tremor,
    Variability,
    Weakness,
    build_impairments,
    describe,
    load_profile,
    make_impairment,
    profile_path,
)
from nms_gym.impairments.base import SIGMA_S_FREQ_EXPONENT
from nms_gym.loop.modifiers import LoopModifiers

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "nms_gym" / "impairments"
TARGET = ImpairmentTarget(flexors=(0,), extensors=(1,), n_cpg=1, substep_dt=1e-3, control_dt=0.02)
HEALTHY_CMD = (0.5, 10.0, 1.0, 0.1)  # i_inj, sigma_s, alpha_MLR, theta_MLR


def _cmd(n: int, n_cpg: int = 1, values=HEALTHY_CMD) -> np.ndarray:
    return np.tile(np.asarray(values, dtype=np.float64), (n, n_cpg, 1))


def _step(imps, t, n, activity=None, values=HEALTHY_CMD):
    cmd = _cmd(n, imps[0].target.n_cpg if imps else 1, values)
    mods = LoopModifiers.neutral(n)
    act = np.zeros(n) if activity is None else activity
    for imp in imps:
        imp.apply(np.full(n, t) if np.isscalar(t) else t, cmd, mods, act)
    return cmd, mods


def _ready(imp: Impairment, n: int = 4, seed: int = 0, target: ImpairmentTarget = TARGET) -> Impairment:
    imp.bind(target)
    imp.reset(np.random.default_rng(seed), n)
    return imp


def _onset_now(imp: Impairment) -> Impairment:
    """Make the pending episode onsets of a freezing / festination impairment fall at t = 0 (white-box: a valid
    hazard is at most 1/s, so a test that needs an onset at the first step sets the drawn onset times)."""
    imp._next[:] = 0.0
    return imp


# ----------------------------------------------------------------------------------------------------------------------
# profiles and names
# ----------------------------------------------------------------------------------------------------------------------


def test_profile_files_match_names_and_symlink():
    files = sorted(p.stem for p in (PKG / "profiles").glob("*.toml"))
    assert files == sorted(PROFILE_NAMES)
    link = ROOT / "configs" / "pd"
    assert link.is_symlink() and link.resolve() == (PKG / "profiles").resolve()
    assert profile_path("mild").resolve() == (PKG / "profiles" / "mild.toml").resolve()


@pytest.mark.parametrize("name", PROFILE_NAMES)
def test_every_profile_loads_and_builds(name):
    prof = load_profile(name)
    assert prof.description
    imps = build_impairments(name, TARGET)
    assert [i.name for i in imps] == [s.name for s in prof.impairments]
    n = 3
    for imp in imps:
        imp.reset(np.random.default_rng(1), n)
    cmd, _ = _step(imps, 0.0, n)
    assert np.all(np.isfinite(cmd)) and np.all(cmd[:, :, 1] > 0)
    for imp in imps:
        for key, val in imp.state_info().items():
            assert val.shape == (n,), key


def test_profile_contents():
    assert build_impairments("healthy", TARGET) == []
    assert build_impairments(None, TARGET) == []
    assert build_impairments([], TARGET) == []
    core = ["hypokinesia", "rigidity", "tremor", "variability"]
    for sev in ("mild", "moderate"):
        imps = build_impairments(sev, TARGET)
        assert [i.name for i in imps] == core and {i.severity for i in imps} == {sev}
    severe = build_impairments("severe", TARGET)
    assert [i.name for i in severe] == [*core, "freezing"] and {i.severity for i in severe} == {"severe"}
    for single in ("tremor", "freezing", "rigidity", "hypokinesia"):
        assert [i.name for i in build_impairments(single, TARGET)] == [single]


def test_unknown_names_list_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown profile 'moderat'.*healthy.*hypokinesia"):
        build_impairments("moderat", TARGET)
    with pytest.raises(ValueError, match=r"unknown profile"):
        load_profile("nope")
    with pytest.raises(ValueError, match=r"unknown impairment 'tremmor'.*hypokinesia.*weakness"):
        build_impairments(["tremmor"], TARGET)
    with pytest.raises(ValueError, match=r"unknown impairment"):
        make_impairment("dyskinesia")
    with pytest.raises(ValueError, match=r"unknown severity.*mild"):
        build_impairments(["tremor:extreme"], TARGET)
    with pytest.raises(ValueError, match=r"unknown severity.*mild"):
        Tremor("extreme")
    with pytest.raises(ValueError, match=r"not found"):
        load_profile("/nonexistent/profile.toml")


def test_profile_with_unknown_key_fails_naming_it(tmp_path):
    bad_top = tmp_path / "bad_top.toml"
    bad_top.write_text('description = "x"\ncolour = "red"\nimpairments = []\n')
    with pytest.raises(ConfigError, match=r"colour"):
        load_profile(bad_top)
    bad_entry = tmp_path / "bad_entry.toml"
    bad_entry.write_text('description = "x"\n[[impairments]]\nname = "tremor"\nsevrity = "mild"\n')
    with pytest.raises(ConfigError, match=r"sevrity"):
        load_profile(bad_entry)
    bad_param = tmp_path / "bad_param.toml"
    bad_param.write_text('description = "x"\n[[impairments]]\nname = "tremor"\nparams = { amplitud = 0.1 }\n')
    with pytest.raises(ConfigError, match=r"amplitud.*amplitude"):
        load_profile(bad_param)
    bad_name = tmp_path / "bad_name.toml"
    bad_name.write_text('description = "x"\n[[impairments]]\nname = "tremors"\n')
    with pytest.raises(ConfigError, match=r"tremors"):
        load_profile(bad_name)


def test_custom_profile_file_and_list_forms(tmp_path):
    p = tmp_path / "custom.toml"
    p.write_text(
        'description = "custom"\n[[impairments]]\nname = "hypokinesia"\nseverity = "severe"\n'
        "params = { alpha_factor = 0.5 }\n"
    )
    (imp,) = build_impairments(p, TARGET)
    assert imp.severity == "severe" and imp.magnitudes.alpha_factor == 0.5 and imp.magnitudes.mn_gain == 0.9
    (imp2,) = build_impairments(str(p), TARGET)
    assert imp2.magnitudes == imp.magnitudes
    obj = Weakness("mild")
    imps = build_impairments(
        ["tremor", "rigidity:severe", {"name": "freezing", "severity": "mild", "params": {"trembling": False}}, obj],
        TARGET,
    )
    assert [(i.name, i.severity) for i in imps] == [
        ("tremor", "moderate"),
        ("rigidity", "severe"),
        ("freezing", "mild"),
        ("weakness", "mild"),
    ]
    assert imps[2].magnitudes.trembling is False and imps[3] is obj and obj.target is TARGET
    assert [d["name"] for d in describe(imps)] == ["tremor", "rigidity", "freezing", "weakness"]


def test_magnitudes_file_complete_and_commented():
    text = (PKG / "magnitudes.toml").read_text()
    tables = re.findall(r"^\[(\w+)\.(\w+)\]", text, flags=re.M)
    assert sorted({name for name, _ in tables}) == sorted(IMPAIRMENT_NAMES)
    for name in IMPAIRMENT_NAMES:
        assert sorted(sev for n, sev in tables if n == name) == sorted(SEVERITIES)
    for line in text.splitlines():
        if "=" in line and not line.lstrip().startswith("#"):
            source = re.search(r"\[(notes|design|derived|calibrated)", line)
            assert "#" in line and source, f"no unit/source comment: {line}"
    for name in IMPAIRMENT_NAMES:  # every severity parses
        for sev in SEVERITIES:
            make_impairment(name, sev)


def test_network_calibration_replaces_only_its_values(tmp_path, monkeypatch):
    """``calibrations/hip_swing_v1.toml``: its values replace magnitudes.toml's, every other one is kept; the
    engine's target for the v1 network carries it, so profiles built by name use it."""
    from nms_gym.impairments import base

    assert base.CALIBRATIONS == ("hip_swing_v1", "hip_swing_v1_grid")
    grid = (PKG / "calibrations" / "hip_swing_v1_grid.toml").read_text()
    for line in grid.splitlines():
        if "=" in line and not line.lstrip().startswith("#"):
            assert re.search(r"#.*\[calibrated v1( grid)?\]", line), f"no source tag: {line}"
    text = (PKG / "calibrations" / "hip_swing_v1.toml").read_text()
    for line in text.splitlines():
        if "=" in line and not line.lstrip().startswith("#"):
            assert re.search(r"#.*\[calibrated v1\].*hip ROM -[\d.]+ %", line), f"no measurement comment: {line}"
    v0 = make_impairment("rigidity", "moderate")
    v1 = make_impairment("rigidity", "moderate", calibration="hip_swing_v1")
    assert (v0.magnitudes.tonic, v1.magnitudes.tonic) == (0.07, 0.02)
    assert v1.magnitudes.passive_factor == v0.magnitudes.passive_factor == 1.4
    assert make_impairment("tremor", "moderate", calibration="hip_swing_v1").magnitudes == Tremor("moderate").magnitudes
    target = ImpairmentTarget(calibration="hip_swing_v1")
    imps = build_impairments("moderate", target)
    rig = next(i for i in imps if i.name == "rigidity")
    assert rig.magnitudes.tonic == 0.02 and describe([rig])[0]["calibration"] == "hip_swing_v1"
    assert next(i for i in build_impairments(["rigidity"], TARGET) if i.name == "rigidity").magnitudes.tonic == 0.07
    with pytest.raises(ValueError, match=r"ImpairmentTarget\.calibration: unknown calibration 'v9'"):
        ImpairmentTarget(calibration="v9")
    with pytest.raises(ConfigError, match="calibration: unknown 'v9'"):
        make_impairment("rigidity", "moderate", calibration="v9")
    # a calibration file is as strict as the magnitudes file: unknown keys and tables are named
    bad = tmp_path / "calibrations"
    bad.mkdir()
    (bad / "hip_swing_v1.toml").write_text("[rigidity.moderate]\ntonicc = 0.02\n")
    monkeypatch.setattr(base, "_magnitudes_file", _patched_files(base._magnitudes_file, bad))
    with pytest.raises(ConfigError, match=r"rigidity.moderate\]: unknown key\(s\) \['tonicc'\]"):
        make_impairment("rigidity", "moderate", calibration="hip_swing_v1")


def _patched_files(original, folder: Path):
    from nms_gym._config import read_toml

    def files(calibration: str = ""):
        return read_toml(folder / f"{calibration}.toml") if calibration else original()

    return files


def test_engine_uses_the_networks_calibration():
    from nms_gym.engine import Engine, EngineConfig

    for task, tonic in (("hip_swing_v1", 0.02), ("hip_swing", 0.07)):
        eng = Engine(1, EngineConfig(task=task, control_dt=0.02, impairments="moderate"))
        assert eng.target.calibration == ("hip_swing_v1" if task == "hip_swing_v1" else "")
        assert next(i for i in eng.impairments if i.name == "rigidity").magnitudes.tonic == tonic


def test_overrides_and_validation():
    imp = Hypokinesia("moderate", alpha_factor=0.5)
    assert imp.magnitudes.alpha_factor == 0.5 and imp.magnitudes.mn_gain == 0.95
    assert "alpha_factor=0.5" in repr(imp)
    with pytest.raises(ConfigError, match=r"alpha_facter.*alpha_factor"):
        Hypokinesia("moderate", alpha_facter=0.5)
    with pytest.raises(ConfigError, match=r"alpha_factor"):
        Hypokinesia("moderate", alpha_factor=-1.0)
    with pytest.raises(ConfigError, match=r"duration_range_s"):
        Freezing("severe", duration_range_s=(5.0, 1.0))
    with pytest.raises(RuntimeError, match=r"ImpairmentTarget"):
        Tremor().reset(np.random.default_rng(0), 2)
    imp = _ready(Tremor(), n=2)
    with pytest.raises(ValueError, match=r"command"):
        imp.apply(np.zeros(2), _cmd(3), LoopModifiers.neutral(2), np.zeros(2))
    with pytest.raises(ValueError, match=r"activity"):
        imp.apply(np.zeros(2), _cmd(2), LoopModifiers.neutral(2), np.zeros(3))
    with pytest.raises(ValueError, match=r"flexors"):
        ImpairmentTarget(flexors=(16,))


# ----------------------------------------------------------------------------------------------------------------------
# each impairment's effect
# ----------------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("sev", "alpha", "gain", "red"),
    [("mild", 0.95, 0.97, 0.0), ("moderate", 0.9, 0.95, 0.1), ("severe", 0.85, 0.9, 0.2)],
)
def test_hypokinesia(sev, alpha, gain, red):
    imp = _ready(Hypokinesia(sev))
    cmd, mods = _step([imp], 1.0, 4)
    i0, s0, a0, th0 = HEALTHY_CMD
    np.testing.assert_allclose(cmd[:, 0, 2], a0 * alpha)
    np.testing.assert_allclose(cmd[:, 0, 0], i0 * (1.0 - red))
    np.testing.assert_array_equal(cmd[:, 0, 1], s0)  # timing spared
    np.testing.assert_array_equal(cmd[:, 0, 3], th0)
    np.testing.assert_allclose(mods.mn_gain[:, :2], gain)
    np.testing.assert_array_equal(mods.mn_gain[:, 2:], 1.0)
    assert imp.body_params(Gait2deParams.default()) is not None


@pytest.mark.parametrize(
    ("sev", "tonic", "factor"), [("mild", 0.03, 1.2), ("moderate", 0.07, 1.4), ("severe", 0.08, 1.6)]
)
def test_rigidity(sev, tonic, factor):
    imp = _ready(Rigidity(sev), n=3)
    cmd, mods = _step([imp], 0.0, 3)
    np.testing.assert_allclose(mods.u_tonic[:, :2], tonic)
    np.testing.assert_array_equal(mods.u_tonic[:, 2:], 0.0)
    np.testing.assert_array_equal(cmd, _cmd(3))
    p0 = Gait2deParams.default()
    p1 = imp.body_params(p0)
    assert p1.joints.k1_linear == pytest.approx(p0.joints.k1_linear * factor)
    assert p1.joints.damping == pytest.approx(p0.joints.damping * factor)
    assert p1.muscle.kpee == pytest.approx(p0.muscle.kpee * factor)
    assert p1.joints.k2_limit == p0.joints.k2_limit and p1.muscles == p0.muscles


@pytest.mark.parametrize(("sev", "factor"), [("mild", 0.9), ("moderate", 0.8), ("severe", 0.6)])
def test_weakness(sev, factor):
    imp = Weakness(sev).bind(TARGET)
    p0 = Gait2deParams.default()
    p1 = imp.body_params(p0)
    for name in ("R_Iliopsoas", "R_Glutei"):
        assert p1.muscle_by_name(name).fmax == pytest.approx(p0.muscle_by_name(name).fmax * factor)
    assert p1.muscle_by_name("R_Vasti").fmax == p0.muscle_by_name("R_Vasti").fmax
    assert p1.muscle_by_name("L_Iliopsoas").fmax == p0.muscle_by_name("L_Iliopsoas").fmax


@pytest.mark.parametrize(("sev", "frac"), [("mild", 0.2), ("moderate", 0.3), ("severe", 0.4)])
def test_sensor_delay(sev, frac):
    imp = _ready(SensorDelay(sev))
    _, mods = _step([imp], 0.0, 4)
    assert imp.delay_substeps == round(frac * 0.030 / 1e-3)
    np.testing.assert_array_equal(mods.sensor_delay, round(frac * 0.030 / 1e-3))
    half = ImpairmentTarget(substep_dt=5e-4)
    imp2 = _ready(SensorDelay(sev), target=half)
    assert imp2.delay_substeps == round(frac * 0.030 / 5e-4)
    both = [_ready(SensorDelay("mild")), _ready(SensorDelay("severe"))]
    _, mods = _step(both, 0.0, 4)
    np.testing.assert_array_equal(mods.sensor_delay, 6 + 12)  # delays add


@pytest.mark.parametrize(("sev", "amp"), [("mild", 0.02), ("moderate", 0.05), ("severe", 0.10)])
def test_tremor_frequency_antiphase_and_gate(sev, amp):
    n = 64
    imp = _ready(Tremor(sev), n=n, seed=3)
    act = np.linspace(0.0, 1.0, n)
    freqs = []
    for k in range(250):
        cmd, mods = _step([imp], k * TARGET.control_dt, n, activity=act)
        freqs.append(imp.state_info()["tremor_freq_hz"])
        live = act < 1.0
        np.testing.assert_array_equal(mods.tremor_freq[live], freqs[-1][live])
        np.testing.assert_allclose(mods.tremor_amp[:, 0], amp * (1.0 - act))
        np.testing.assert_allclose(mods.tremor_amp[:, 1], amp * (1.0 - act))
        np.testing.assert_array_equal(mods.tremor_amp[:, 2:], 0.0)
        # antiphase wherever the amplitude is non-zero (a zero amplitude writes no oscillator)
        dphi = np.mod(mods.tremor_phase[live, 1] - mods.tremor_phase[live, 0], 2 * np.pi)
        np.testing.assert_allclose(dphi, np.pi)
    freqs = np.array(freqs)
    assert freqs.min() >= 4.0 and freqs.max() <= 6.0
    assert np.std(freqs[:, 0]) > 0.0  # jitter
    assert np.ptp(freqs[0]) > 1.0  # per-episode base frequencies spread over the band
    np.testing.assert_array_equal(imp.state_info()["tremor_freq_hz"], freqs[-1])
    np.testing.assert_array_equal(cmd, _cmd(n))  # acts below the command


def test_tremor_sinusoid_is_continuous_across_steps():
    imp = _ready(Tremor("moderate", jitter_sd_hz=0.5, jitter_tau_s=0.1), n=8, seed=5)
    dt = TARGET.control_dt
    prev = None
    for k in range(200):
        t = k * dt
        _, mods = _step([imp], t, 8)
        f, ph = mods.tremor_freq, mods.tremor_phase[:, 0]
        if prev is not None:
            f0, ph0 = prev
            np.testing.assert_allclose(np.sin(2 * np.pi * f0 * t + ph0), np.sin(2 * np.pi * f * t + ph), atol=1e-9)
        prev = (f.copy(), ph.copy())


def test_freezing_hazard_and_episodes():
    n, dt, horizon = 100, 0.1, 600.0
    target = ImpairmentTarget(control_dt=dt)
    imp = _ready(Freezing("severe"), n=n, seed=11, target=target)
    durations, factors = [], []
    started = np.full(n, np.nan)
    for k in range(int(horizon / dt)):
        t = k * dt
        before = imp.state_info()
        was = before["freezing"]
        cmd, mods = _step([imp], t, n)
        info = imp.state_info()
        on = info["freezing"]
        new = info["freezing_count"] > before["freezing_count"]
        if np.any(on):
            np.testing.assert_allclose(cmd[on, 0, 2], info["freezing_alpha_factor"][on])
            np.testing.assert_array_equal(cmd[on, 0, 0], 0.0)  # i_inj collapses
            assert np.all((mods.tremor_freq[on] >= 3.0) & (mods.tremor_freq[on] <= 8.0))
            np.testing.assert_allclose(mods.tremor_amp[on, :2], 0.08)
            factors.extend(info["freezing_alpha_factor"][new])
        np.testing.assert_array_equal(cmd[~on, 0, :], np.tile(HEALTHY_CMD, (int((~on).sum()), 1)))
        np.testing.assert_array_equal(mods.tremor_amp[~on], 0.0)
        ended = was & (~on | new)  # an episode may follow the previous one within a step
        durations.extend(t - started[ended])
        started[new] = t
    rate = info["freezing_count"].sum() / info["freezing_walk_time_s"].sum()
    assert rate == pytest.approx(1.0 / 30.0, rel=0.1)
    durations = np.array(durations)
    assert durations.size > 500 and durations.min() >= 1.0 - dt and durations.max() <= 10.0 + dt
    assert durations.mean() == pytest.approx(5.5, rel=0.1)
    factors = np.array(factors)
    assert factors.min() >= 0.0 and factors.max() <= 0.1
    assert factors.min() < 0.01 and factors.max() > 0.09  # drawn over the whole range


def test_freezing_mild_never_freezes_and_trembling_optional():
    imp = _ready(Freezing("mild"), n=20)
    for k in range(500):
        cmd, _ = _step([imp], k * 0.02, 20)
    assert not imp.state_info()["freezing"].any() and imp.state_info()["freezing_count"].sum() == 0
    quiet = _onset_now(_ready(Freezing("severe", trembling=False), n=5))
    cmd, mods = _step([quiet], 0.02, 5)
    assert quiet.state_info()["freezing"].all()
    np.testing.assert_array_equal(mods.tremor_amp, 0.0)
    assert np.all(cmd[:, 0, 2] <= 0.1)


@pytest.mark.parametrize("sev", SEVERITIES)
def test_variability_ou_stationary_sd_and_effect(sev):
    imp = _ready(Variability(sev), n=4000, seed=2)
    m = imp.magnitudes
    lag = round(m.tau_s / TARGET.control_dt)
    xs0 = imp.state_info()["variability_sigma_s_noise"]
    assert np.std(xs0) == pytest.approx(m.sigma_s_sd, rel=0.05)  # stationary from the start
    for k in range(lag):
        info = imp.state_info()
        cmd, _ = _step([imp], k * TARGET.control_dt, 4000)
        np.testing.assert_allclose(cmd[:, 0, 1], HEALTHY_CMD[1] * np.exp(info["variability_sigma_s_noise"]))
        np.testing.assert_allclose(cmd[:, 0, 0], HEALTHY_CMD[0] + info["variability_i_inj_noise"])
        np.testing.assert_array_equal(cmd[:, 0, 2:], _cmd(4000)[:, 0, 2:])
    info = imp.state_info()
    assert np.std(info["variability_sigma_s_noise"]) == pytest.approx(m.sigma_s_sd, rel=0.05)
    assert np.std(info["variability_i_inj_noise"]) == pytest.approx(m.i_inj_sd, rel=0.05)
    corr = np.corrcoef(xs0, info["variability_sigma_s_noise"])[0, 1]
    assert corr == pytest.approx(math.exp(-lag * TARGET.control_dt / m.tau_s), abs=0.05)


@pytest.mark.parametrize(
    ("sev", "gain", "decay"), [("mild", 0.1, 0.02), ("moderate", 0.2, 0.035), ("severe", 0.3, 0.05)]
)
def test_festination_ramp_decay_and_reset(sev, gain, decay):
    imp = _onset_now(_ready(Festination(sev, onset_hazard_per_s=1.0, ramp_cycles_range=(8, 8)), n=2))
    sig_mult, alpha_mult, on = [], [], []
    for k in range(1500):
        cmd, _ = _step([imp], k * TARGET.control_dt, 2)
        sig_mult.append(cmd[0, 0, 1] / HEALTHY_CMD[1])
        alpha_mult.append(cmd[0, 0, 2] / HEALTHY_CMD[2])
        on.append(imp.state_info()["festination"][0])
    sig_mult, alpha_mult, on = map(np.asarray, (sig_mult, alpha_mult, on))
    ends = np.flatnonzero(on[:-1] & ~on[1:]) + 1  # steps whose apply ended the run (still perturbed)
    assert ends.size >= 1  # the run ended and reset
    first = slice(0, ends[0] + 1)
    freq_gain = sig_mult[first] ** SIGMA_S_FREQ_EXPONENT - 1.0
    assert freq_gain.max() == pytest.approx(gain, rel=0.05) and freq_gain[0] == pytest.approx(0.0)
    assert np.all(np.diff(sig_mult[first]) >= -1e-12)  # ramps up
    assert alpha_mult[first].min() == pytest.approx((1 - decay) ** 7, rel=1e-9)  # decays per cycle over 8 cycles
    assert np.all(np.diff(alpha_mult[first]) <= 1e-12)
    assert sig_mult[ends[0] + 1] == 1.0 and alpha_mult[ends[0] + 1] == 1.0  # reset
    run_s = ends[0] * TARGET.control_dt  # from step 1 (the first step after the onset at 0) to the last
    assert 8 * 1.1539 / (1 + gain) < run_s < 8 * 1.1539  # eight cycles at the rising frequency


# ----------------------------------------------------------------------------------------------------------------------
# composition, determinism, sigma_s floor, masked resets
# ----------------------------------------------------------------------------------------------------------------------


def test_composition_rules():
    n = 3
    imps = [
        _ready(Hypokinesia("moderate"), n),
        _ready(Hypokinesia("severe"), n),
        _ready(Rigidity("mild"), n),
        _ready(Rigidity("severe"), n),
        _ready(Tremor("mild"), n),
        _onset_now(_ready(Freezing("severe"), n)),
    ]
    cmd, mods = _step(imps, 0.02, n)
    np.testing.assert_allclose(mods.mn_gain[:, :2], 0.95 * 0.9)  # gains multiply
    np.testing.assert_allclose(mods.u_tonic[:, :2], 0.03 + 0.08)  # tonic adds
    np.testing.assert_allclose(mods.tremor_amp[:, :2], 0.02 + 0.08)  # tremor amplitudes add
    f_trembling = imps[-1]._tfreq
    np.testing.assert_allclose(mods.tremor_freq, f_trembling)  # the stronger source sets the frequency
    np.testing.assert_allclose(cmd[:, 0, 2], 0.9 * 0.85 * imps[-1].state_info()["freezing_alpha_factor"])
    np.testing.assert_array_equal(cmd[:, 0, 0], 0.0)


def _run(spec, seed, n=4, steps=400):
    imps = build_impairments(spec, ImpairmentTarget(n_cpg=2))
    rng = np.random.default_rng(seed)
    for imp in imps:
        imp.reset(rng, n)
    trace = []
    for k in range(steps):
        cmd = _cmd(n, 2)
        mods = LoopModifiers.neutral(n)
        for imp in imps:
            imp.apply(np.full(n, k * 0.02), cmd, mods, np.full(n, 0.5))
        info = [v for imp in imps for v in imp.state_info().values()]
        arrays = [cmd, mods.mn_gain, mods.tremor_amp, mods.tremor_freq, mods.tremor_phase, *info]
        trace.append(np.concatenate([np.asarray(a, dtype=float).ravel() for a in arrays]))
    return np.array(trace)


def test_determinism_given_the_seed():
    spec = [*IMPAIRMENT_NAMES[:4], "festination:severe", "variability:severe", "sensor_delay", "weakness"]
    spec[3] = {"name": "freezing", "severity": "severe", "params": {"hazard_per_s": 0.5}}
    a, b, c = _run(spec, 7), _run(spec, 7), _run(spec, 8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_sigma_s_stays_positive():
    n = 200
    imps = [_ready(Variability("severe", sigma_s_sd=0.5), n), _onset_now(_ready(Festination("severe"), n))]
    for k in range(300):
        for s0 in (0.3, 0.6, 10.0):
            cmd, _ = _step(imps, k * 0.02, n, values=(0.0, s0, 1.0, 0.0))
            assert np.all(cmd[:, 0, 1] > 0.0)
            assert np.all(cmd[:, 0, 1] >= min(SIGMA_S_FLOOR, s0) - 1e-12)


def test_masked_reset_resamples_only_selected_envs():
    imp = _ready(Tremor("moderate"), n=6, seed=0)
    base = imp._base.copy()
    mask = np.array([True, False, True, False, False, False])
    imp.reset(np.random.default_rng(99), 6, mask=mask)
    np.testing.assert_array_equal(imp._base[~mask], base[~mask])
    assert not np.any(imp._base[mask] == base[mask])
    with pytest.raises(ValueError, match=r"masked reset"):
        imp.reset(np.random.default_rng(0), 5, mask=np.ones(5, bool))


def test_registry_consistent():
    assert set(IMPAIRMENT_NAMES) == set(IMPAIRMENTS)
    for name, cls in IMPAIRMENTS.items():
        assert cls.name == name and issubclass(cls, Impairment)


# ---------------------------------------------------------------------------------------------------------------
# the PD direction over the commands (issue 25 item 5): nms_gym/HipSwing-PD-*-v2
_GRID = [(s, a) for s in (8, 10, 12, 13, 14, 15, 16, 18, 20) for a in (0.8, 1.0, 1.2)]


def _grid_rom(env_id: str, seeds: int, steps: int, seed: int, commands=_GRID) -> dict[str, np.ndarray]:
    """(len(commands), seeds) clinical hip ROM and cycle-time CV of ``env_id`` under each constant command
    (σs, α_MLR; i_inj 0, θ_MLR 0), one sub-env per command and seed, ``steps`` control steps."""
    import gymnasium as gym

    from nms_gym.neural.command import COMMAND_HIGH, COMMAND_LOW

    n = len(commands) * seeds
    cmd = np.array([[0.0, s, a, 0.0] for (s, a) in commands for _ in range(seeds)])
    action = (2 * (cmd - COMMAND_LOW) / (COMMAND_HIGH - COMMAND_LOW) - 1).astype(np.float32)
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", max_episode_steps=steps)
    venv.reset(seed=seed)
    for _ in range(steps):
        *_, info = venv.step(action)
    return {m: info[f"clinical_{m}"].reshape(len(commands), seeds) for m in ("hip_rom_rad", "cycle_time_cv")}


@pytest.mark.slow
def test_pd_v2_lowers_the_hip_rom_at_every_command_of_the_grid_where_v1_reverses():
    """On 27 constant commands (σs 8–20 × α_MLR 0.8–1.2), seed 7 (not one of the calibration's), 40 s: every -v2
    profile lowers the per-cycle hip ROM at every command (by ≥ 0.5 %) and raises the cycle-time CV; the -v1
    moderate profile (calibrations/hip_swing_v1.toml) raises the ROM at some command (why -v2 exists)."""
    healthy = _grid_rom("nms_gym/HipSwing-v1", 1, 2000, 7)
    for profile in ("mild", "moderate", "severe"):
        pd = _grid_rom(f"nms_gym/HipSwing-PD-{profile}-v2", 1, 2000, 7)
        change = pd["hip_rom_rad"][:, 0] / healthy["hip_rom_rad"][:, 0] - 1.0
        worst = int(np.argmax(change))
        assert change.max() <= -0.005, (profile, _GRID[worst], change.max())
        assert np.all(pd["cycle_time_cv"] > healthy["cycle_time_cv"]), profile
    with pytest.warns(DeprecationWarning, match="upgrading to version `v2`"):  # (Gymnasium: a newer version exists)
        v1 = _grid_rom("nms_gym/HipSwing-PD-moderate-v1", 1, 2000, 7)
    assert (v1["hip_rom_rad"][:, 0] / healthy["hip_rom_rad"][:, 0]).max() > 1.0


@pytest.mark.slow
def test_pd_v2_profiles_at_the_papers_command_meet_the_clinical_bands():
    """The paper's command (σs 10, α_MLR 1), 3 seeds × 100 s (the severe profile's freezing episodes come once per
    30 s), paired with healthy: mild −10…−15 %, moderate −15…−25 %, severe −25…−30 % hip ROM
    (docs/notes/pd_and_validation.md §1.2; the README's table)."""
    paper = [(10, 1.0)]
    healthy = _grid_rom("nms_gym/HipSwing-v1", 3, 5000, 100, paper)["hip_rom_rad"].mean()
    for profile, (lo, hi) in (("mild", (-0.15, -0.10)), ("moderate", (-0.25, -0.15)), ("severe", (-0.30, -0.25))):
        rom = _grid_rom(f"nms_gym/HipSwing-PD-{profile}-v2", 3, 5000, 100, paper)["hip_rom_rad"].mean()
        assert lo <= rom / healthy - 1.0 <= hi, (profile, rom / healthy - 1.0)


def test_a_bad_pd_calibration_is_named():
    import gymnasium as gym

    with pytest.raises(ValueError, match=r"pd_calibration: expected None .* 'hip_swing_v1_grid'\], got 'v9'"):
        gym.make("nms_gym/HipSwing-v1", pd_calibration="v9")
    env = gym.make("nms_gym/HipSwing-v1", impairments="moderate", pd_calibration="")  # magnitudes.toml itself
    rig = next(i for i in env.unwrapped.engine.impairments if i.name == "rigidity")
    assert rig.magnitudes.tonic == 0.07
