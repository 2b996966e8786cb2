"""Tests of nms_gym.bg: parameters and errors, the published behaviours (beta with dopamine loss, its suppression by
130-Hz STN stimulation, two-channel selection), the stepper against the simulator, and the GPi → MLR map.

The thresholds are set against measured values (docs/bg/metrics.json) with room for numerical change but not for a
change of behaviour: e.g. the healthy beta power (0.34 (spikes/s)²) must stay below 1.0, which the circuit at
dopamine 0.2 (4.4) misses. The physiology targets (rate directions, selection, movement, bursts, the stimulation's
frequency response) are those of the DBS issue, after the sources named in ``nms_gym/bg/bg.toml``.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
import tomllib

import numpy as np
import pytest

from nms_gym._config import ConfigError
from nms_gym.bg import (
    DBS,
    RATE_NAMES,
    BGCircuit,
    BGDivergenceError,
    BGParams,
    MLRMapParams,
    equilibrium,
    linear_stability,
    mlr_command_from_gpi,
    simulate_bg,
)
from nms_gym.bg.analysis import (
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
from nms_gym.bg.params import DEFAULT_TOML

DT = 0.0005  # s, the stepper's default step
T_END = 10.0  # s, noisy runs for spectra (1-s Welch segments after 1 s)
LEVELS = (1.0, 0.8, 0.6, 0.4, 0.2, 0.1, 0.0)


def kick(c0: float = 20.0):
    """Cortex with a 20-ms, +5 spikes/s pulse at 0.1 s: perturbs a noise-free run off its equilibrium."""
    return lambda t: c0 + 5.0 if 0.1 <= t < 0.12 else c0


@pytest.fixture(scope="module")
def sweep() -> dict[float, tuple[np.ndarray, dict[str, np.ndarray]]]:
    """Noisy 10-s runs (seed 0) at each dopamine level."""
    return {d: simulate_bg(BGParams(dopamine=d), T_END, DT, seed=0) for d in LEVELS}


# ---------------------------------------------------------------------------------------------------------------------
# parameters and the package file
def test_dataclass_defaults_equal_package_toml() -> None:
    with DEFAULT_TOML.open("rb") as fh:
        data = tomllib.load(fh)
    for cls, table in ((BGParams, "bg"), (MLRMapParams, "mlr_map")):
        names = {f.name for f in dataclasses.fields(cls)}
        assert set(data[table]) == names, f"[{table}] keys differ from {cls.__name__} fields"
        default = cls()
        for name, value in data[table].items():
            assert getattr(default, name) == value, f"{cls.__name__}.{name}: dataclass default != bg.toml"
    assert BGParams.default() == BGParams()
    assert MLRMapParams.default() == MLRMapParams()


def test_every_toml_value_has_a_unit_comment_and_a_source_tag() -> None:
    for line in DEFAULT_TOML.read_text().splitlines():
        if re.match(r"^\s*[A-Za-z_]\w*\s*=", line):
            assert "#" in line, f"no comment on: {line}"
            comment = line.split("#", 1)[1]
            assert re.search(r"\[(HTB|Pav|GPR|Moran|rates|unverified|derived|tuned|ours|seed)\]", comment), line


def test_unknown_toml_key_is_named(tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[bg]\ndopamine = 0.5\nw_GS_healty = 4.0\n")
    with pytest.raises(ConfigError, match="w_GS_healty"):
        BGParams.from_toml(bad)
    bad.write_text("[mlr_map]\ngain_alpha = -0.4\n")
    with pytest.raises(ConfigError, match="gain_alpha"):
        MLRMapParams.from_toml(bad)
    bad.write_text("[bg]\ndopamine = 1.5\n")
    with pytest.raises(ConfigError, match="dopamine"):
        BGParams.from_toml(bad)
    good = tmp_path / "good.toml"
    good.write_text("[bg]\ndopamine = 0\nn_channels = 3\n")
    assert BGParams.from_toml(good) == BGParams(dopamine=0.0, n_channels=3)


@pytest.mark.parametrize("value", [-0.1, 1.01, math.nan, math.inf, "0.5", True])
def test_dopamine_out_of_range_is_an_error_naming_the_field(value: object) -> None:
    with pytest.raises(ConfigError, match=r"BGParams\.dopamine"):
        BGParams(dopamine=value)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("n_channels", 0),
        ("n_channels", 2.0),
        ("tau_STN", 0.0),
        ("T_SG", -0.006),
        ("B_GPe", 400.0),
        ("rate_STN_healthy", 300.0),
        ("w_GS_healthy", -1.0),
        ("lambda_depleted", -1.0),
        ("stn_diffuse", 1.5),
        ("dbs_release", 0.0),
        ("noise_sd", -1.0),
    ],
)
def test_bad_params_name_the_field(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=rf"BGParams\.{field}"):
        BGParams(**{field: value})


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"amplitude": 1.5}, "amplitude"),
        ({"amplitude": -0.1}, "amplitude"),
        ({"amplitude": 0.5, "frequency_hz": 0.0}, "frequency_hz"),
        ({"amplitude": 0.5, "pulse_width_s": 0.01}, "pulse_width_s"),  # longer than the 7.7-ms period
        ({"amplitude": 0.5, "pulse_width_s": 0.0}, "pulse_width_s"),
        ({"amplitude": 0.5, "target": "GPi"}, "target"),
        ({"amplitude": 0.5, "onset_s": 2.0, "offset_s": 1.0}, "offset_s"),
        ({"amplitude": math.nan}, "amplitude"),
    ],
)
def test_bad_dbs_names_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ConfigError, match=rf"DBS\.{field}"):
        DBS(**kwargs)


def test_bad_mlr_map_params_name_the_field() -> None:
    with pytest.raises(ConfigError, match=r"MLRMapParams\.gpi_scale"):
        MLRMapParams(gpi_scale=0.0)
    with pytest.raises(ConfigError, match=r"MLRMapParams\.neutral_sigma_s"):
        MLRMapParams(neutral_sigma_s=30.0)


@pytest.mark.parametrize("dt", [0.0, -0.001, math.nan, 0.0007, 0.004, "0.001"])
def test_bad_dt_is_an_error_naming_dt(dt: object) -> None:
    # 0.0007 and 0.004 do not divide the 6-ms / 5-ms delays into whole steps
    with pytest.raises(ValueError, match=r"\bdt\b"):
        simulate_bg(BGParams(), 0.1, dt)
    with pytest.raises(ValueError, match=r"\bdt\b"):
        BGCircuit(BGParams(), dt=dt)


def test_bad_t_end_cortex_and_stepper_inputs_are_named() -> None:
    for t_end in (0.0, -1.0, math.inf, 0.0001):
        with pytest.raises(ValueError, match="t_end"):
            simulate_bg(BGParams(), t_end, DT)
    with pytest.raises(ValueError, match="cortex"):
        simulate_bg(BGParams(), 0.01, DT, cortex=np.ones((7, 2)))
    with pytest.raises(ValueError, match="cortex"):
        simulate_bg(BGParams(), 0.01, DT, cortex=[20.0, math.nan])
    circ = BGCircuit(BGParams(), n_envs=2)
    with pytest.raises(ValueError, match="cortex"):
        circ.step(np.ones((3, 2)))
    with pytest.raises(ValueError, match="dbs_amplitude"):
        circ.step(dbs_amplitude=[0.5, 1.5])
    with pytest.raises(ValueError, match="dopamine"):
        circ.set_dopamine([0.5, -0.2])
    with pytest.raises(ValueError, match="n_envs"):
        BGCircuit(BGParams(), n_envs=0)


def test_divergence_is_reported_not_silent() -> None:
    with pytest.raises(BGDivergenceError):  # (cortical rates are bounded: an absurd weight instead)
        simulate_bg(BGParams(w_CS_healthy=1e308, w_CS_depleted=1e308), 0.1, DT)
    circ = BGCircuit(BGParams(), n_envs=3)
    circ.step()
    with pytest.raises(BGDivergenceError, match="env 0"):
        circ.step(cortex=1e308)


# ---------------------------------------------------------------------------------------------------------------------
# API shapes and the equilibrium
def test_simulate_bg_shapes_and_names() -> None:
    t, r = simulate_bg(BGParams(n_channels=3), 0.1, DT, seed=1)
    assert t.shape == (201,) and t[0] == 0.0 and t[-1] == pytest.approx(0.1)
    assert set(RATE_NAMES) <= set(r) and {"STN", "GPe", "GPi", "D1", "D2", "Thal"} <= set(r)
    for v in r.values():
        assert v.shape == (201, 3) and np.all(np.isfinite(v)) and np.all(v > 0.0)
    t, r = simulate_bg(BGParams(n_channels=1), 0.05, 0.001, cortex=lambda s: 20.0 + s)
    assert r["GPi"].shape == (51, 1)


def test_healthy_equilibrium_has_the_target_rates_and_is_kept_exactly() -> None:
    p = BGParams()
    eq = equilibrium(p)
    for name in ("D1", "STN", "GPe", "GPi", "Thal"):
        np.testing.assert_allclose(eq[name], getattr(p, f"rate_{name}_healthy"), rtol=1e-9)
    # started at its equilibrium without noise, the circuit stays there
    _, r = simulate_bg(p.replace(noise_sd=0.0), 0.5, DT)
    for name in ("STN", "GPe", "GPi"):
        assert np.max(np.abs(r[name] - eq[name])) < 1e-9
    # the classical rate changes of depletion at the equilibrium: STN, GPi, D2 up; GPe, D1, thalamus down
    dep = equilibrium(p.replace(dopamine=0.0))
    assert dep["STN"][0] > eq["STN"][0] and dep["GPi"][0] > eq["GPi"][0] + 10.0 and dep["GPe"][0] < eq["GPe"][0]
    assert dep["D2"][0] > 2.0 * eq["D2"][0] and dep["D1"][0] < eq["D1"][0]
    assert dep["Thal"][0] < eq["Thal"][0]


def test_depletion_moves_the_mean_rates_in_the_published_directions(sweep) -> None:
    """MPTP primates: STN up, GPe down, GPi up (bg.toml [rates]); measured over the noisy, oscillating runs (1-10 s):
    STN +33 %, GPe -18 %, GPi +36 % at dopamine 0."""

    def mean(d: float, name: str) -> float:
        t, r = sweep[d]
        return float(r[name][t >= 1.0].mean())

    change = {x: 100.0 * (mean(0.0, x) / mean(1.0, x) - 1.0) for x in ("STN", "GPe", "GPi")}
    assert 30.0 <= change["STN"] <= 50.0, change
    assert change["GPe"] <= -10.0, change
    assert 20.0 <= change["GPi"] <= 40.0, change


# ---------------------------------------------------------------------------------------------------------------------
# beta oscillations and dopamine
def test_healthy_has_no_sustained_oscillation_and_little_beta(sweep) -> None:
    t, r = simulate_bg(BGParams(noise_sd=0.0), 4.0, DT, cortex=kick())
    assert oscillation_amplitude(t, r["STN"]) < 1e-3  # the kick's response has died out
    t, r = sweep[1.0]
    f, s = stn_spectrum(t, r)
    assert band_power(f, s) < 1.0  # (spikes/s)^2; measured 0.34
    assert not 13.0 <= peak_frequency(f, s) <= 30.0  # no beta peak


def test_depleted_oscillates_in_the_beta_band_with_ten_times_the_power(sweep) -> None:
    t, r = simulate_bg(BGParams(dopamine=0.0, noise_sd=0.0), 4.0, DT, cortex=kick())
    assert oscillation_amplitude(t, r["STN"]) > 30.0  # sustained limit cycle, measured 57 spikes/s peak-to-peak
    f, s = stn_spectrum(*sweep[0.0])
    assert 13.0 <= peak_frequency(f, s) <= 30.0  # measured 16 Hz
    assert band_power(f, s) >= 10.0 * beta_power(*sweep[1.0])


def test_beta_power_rises_monotonically_as_dopamine_falls(sweep) -> None:
    """Flat (noise-driven, within 25 %) from dopamine 1 to 0.6, then rising at every level below (measured 0.34, 0.31,
    0.35, 0.73, 4.4, 78, 404 (spikes/s)² at 1 … 0)."""
    powers = {d: beta_power(*sweep[d]) for d in LEVELS}
    flat = [powers[d] for d in (1.0, 0.8, 0.6)]
    assert max(flat) < 1.25 * min(flat), powers
    falling = [powers[d] for d in (0.6, 0.4, 0.2, 0.1, 0.0)]
    assert all(b > a for a, b in itertools.pairwise(falling)), powers


def test_oscillation_threshold_linear_and_simulated_agree() -> None:
    healthy, depleted = linear_stability(BGParams()), linear_stability(BGParams(dopamine=0.0))
    assert healthy.margin < 0.7 and depleted.margin > 1.1  # measured 0.52 and 1.12
    assert 13.0 <= depleted.frequency_hz <= 30.0
    d_lin = hopf_dopamine()
    d_sim = oscillation_onset_dopamine(t_end=5.0, tol=0.01)
    assert 0.05 < d_lin < 0.2  # measured 0.106
    assert abs(d_sim - d_lin) < 0.03  # measured 0.117


def test_results_do_not_depend_on_the_step() -> None:
    amps = []
    for dt in (0.001, 0.00025):
        t, r = simulate_bg(BGParams(dopamine=0.0, noise_sd=0.0), 4.0, dt, cortex=kick())
        amps.append(oscillation_amplitude(t, r["STN"]))
    assert abs(amps[0] - amps[1]) < 0.01 * amps[1]


# ---------------------------------------------------------------------------------------------------------------------
# deep-brain stimulation
OPERATING = 0.1  # dopamine of nms_gym/DBS-v1 (nms_gym/tasks/dbs.toml)


@pytest.fixture(scope="module")
def dbs_sweep() -> dict:
    """STN beta power at the DBS operating point over a grid of constant stimulations: 3 seeds x 20 s at 1 ms (the
    envs' step), paired with the unstimulated runs of the same seeds."""
    p = BGParams(dopamine=OPERATING)
    seeds = (0, 1, 2)

    def power(dbs: DBS | None) -> float:
        return float(np.mean([beta_power(*simulate_bg(p, 20.0, 0.001, dbs=dbs, seed=s)) for s in seeds]))

    off = power(None)
    grid = {(a, f): power(DBS(a, f)) for a in (0.3, 0.6, 1.0) for f in (0.5, 1.0, 5.0, 20.0, 50.0, 130.0, 185.0)}
    return {"off": off, "grid": grid}


def _suppression(sw: dict, a: float, f: float) -> float:
    return 100.0 * (1.0 - sw["grid"][(a, f)] / sw["off"])


@pytest.mark.parametrize("amplitude", [0.3, 0.6, 1.0])
def test_stimulation_works_through_its_pulses_and_frequency(dbs_sweep, amplitude: float) -> None:
    """The issue's frequency response: <= 1 Hz suppresses <= 5 % at any amplitude (no free lesion: measured 0 %),
    <= 50 Hz <= 30 % (measured 1-4 % at 50 Hz), 20 Hz no better than off (0 %), 130-185 Hz >= 90 % (96-100 %)."""
    for f in (0.5, 1.0):
        assert _suppression(dbs_sweep, amplitude, f) <= 5.0
    for f in (5.0, 20.0, 50.0):
        assert _suppression(dbs_sweep, amplitude, f) <= 30.0
    assert _suppression(dbs_sweep, amplitude, 20.0) <= 2.0  # no better than off
    for f in (130.0, 185.0):
        assert _suppression(dbs_sweep, amplitude, f) >= 90.0


def test_130hz_stn_dbs_keeps_pallidal_rates_and_a_pulse_free_train_does_nothing() -> None:
    p = BGParams(dopamine=OPERATING)
    t0, r0 = simulate_bg(p, 10.0, 0.001, seed=0)
    t, r = simulate_bg(p, 10.0, 0.001, dbs=DBS(0.5, 130.0), seed=0)
    w = t >= 1.0
    assert abs(r["GPi"][w].mean() / r0["GPi"][w].mean() - 1.0) < 0.1  # Moran et al. 2011: pallidal means kept
    # amplitude alone is no lesion: a 0.01-Hz train (one pulse, at its onset) leaves the beta power as it was
    t1, r1 = simulate_bg(p, 10.0, 0.001, dbs=DBS(1.0, 0.01, 60e-6), seed=0)
    assert abs(beta_power(t1, r1) / beta_power(t0, r0) - 1.0) < 0.01


def test_wider_pulses_carry_more_charge_and_block_at_lower_frequency() -> None:
    p = BGParams(dopamine=OPERATING)
    off = beta_power(*simulate_bg(p, 10.0, 0.001, seed=0))
    narrow = beta_power(*simulate_bg(p, 10.0, 0.001, dbs=DBS(0.6, 80.0, 60e-6), seed=0))
    wide = beta_power(*simulate_bg(p, 10.0, 0.001, dbs=DBS(0.6, 80.0, 120e-6), seed=0))
    assert wide < 0.7 * narrow and narrow < off  # measured 10.5, 19.0, 78 (spikes/s)^2


def test_a_movement_input_desynchronises_beta() -> None:
    """Movement lowers STN beta (Kuhn et al. 2004): by >= 30 % at the DBS operating point (measured 70-77 %)."""
    p = BGParams(dopamine=OPERATING)
    for seed in (0, 1):
        rest = beta_power(*simulate_bg(p, 20.0, 0.001, seed=seed))
        moving = beta_power(*simulate_bg(p, 20.0, 0.001, seed=seed, movement=1.0))
        assert moving <= 0.7 * rest


def test_beta_is_bursty_at_the_operating_point_and_ten_times_healthy() -> None:
    """Over 6 seeds x 20 s (a 20-s run alone varies: CV 0.35-0.51, median bursts 0.23-0.43 s): mean envelope CV >= 0.4
    and mean median burst 0.1-0.4 s (measured 0.435 and 0.35 s), beta power >= 10x healthy (measured 70-160x);
    deep in the beta regime the rhythm is sustained instead (CV < 0.3)."""
    cv, med = [], []
    for seed in range(6):
        t, r = simulate_bg(BGParams(dopamine=OPERATING), 20.0, 0.001, seed=seed)
        b = beta_bursts(t, r["STN"])
        cv.append(b["envelope_cv"])
        med.append(b["median_burst_s"])
        if seed < 2:
            assert beta_power(t, r) >= 10.0 * beta_power(*simulate_bg(BGParams(), 20.0, 0.001, seed=seed))
    assert np.mean(cv) >= 0.4, cv
    assert 0.1 <= np.mean(med) <= 0.4, med
    t, r = simulate_bg(BGParams(dopamine=0.0), 20.0, 0.001, seed=0)
    assert beta_bursts(t, r["STN"])["envelope_cv"] < 0.3


# ---------------------------------------------------------------------------------------------------------------------
# selection
def test_the_more_salient_channel_is_disinhibited_when_healthy_and_less_so_when_depleted() -> None:
    res = {}
    for d in (1.0, 0.3):
        t, r = simulate_bg(BGParams(dopamine=d), 3.0, DT, cortex=[25.0, 20.0], seed=0)
        res[d] = selection_metrics(t, r)
    assert res[1.0]["gpi_selected"] < res[1.0]["gpi_other"] - 10.0  # measured 64 vs 85 spikes/s
    assert res[1.0]["fraction_selected"] > 0.99
    assert res[0.3]["contrast"] < 0.75 * res[1.0]["contrast"]  # measured 14.6 vs 21.8 spikes/s


@pytest.mark.parametrize("salience", [22.0, 25.0, 30.0])
def test_depleted_selection_weakens_but_never_inverts(salience: float) -> None:
    """At dopamine 0 the salient channel is still (less) disinhibited: contrast >= 0 (GPR 2001: a failure to select,
    not a choice of the wrong channel); measured 3.0 / 9.5 / 24.9 against 7.1 / 22.0 / 64.8 spikes/s healthy."""
    out = {}
    for d in (1.0, 0.0):
        t, r = simulate_bg(BGParams(dopamine=d), 4.0, 0.001, cortex=[salience, 20.0], seed=0)
        out[d] = selection_metrics(t, r)["contrast"]
    assert out[0.0] >= 0.0, out
    assert out[0.0] < 0.6 * out[1.0], out


# ---------------------------------------------------------------------------------------------------------------------
# the stepper, batching and determinism
def test_stepper_equals_simulate_bg_bit_for_bit() -> None:
    p = BGParams(dopamine=0.2)
    rng = np.random.default_rng(3)
    n_ctrl = 40
    cx = 20.0 + 3.0 * rng.standard_normal((n_ctrl, 2))
    n_sub = round(0.02 / DT)
    circ = BGCircuit(p, n_envs=1, dt=DT, seed=11)
    circ.reset(seed=11, cortex=cx[0])
    circ.set_dbs(DBS(0.4, 130.0, 60e-6, onset_s=0.3))
    states, gpi = [], []
    for k in range(n_ctrl):
        gpi.append(circ.step(cx[k])[0])
        states.append(circ.rates)
    series = np.vstack([np.repeat(cx, n_sub, axis=0), cx[-1:]])
    _, r = simulate_bg(p, n_ctrl * 0.02, DT, cortex=series, dbs=DBS(0.4, 130.0, 60e-6, onset_s=0.3), seed=11)
    for k, st in enumerate(states):
        for name in RATE_NAMES:
            assert np.array_equal(st[name][0], r[name][(k + 1) * n_sub]), (k, name)
    np.testing.assert_allclose(np.array(gpi), r["GPi"][1:].reshape(n_ctrl, n_sub, 2).mean(axis=1), rtol=1e-13)


def test_batched_environments_equal_single_runs_bit_for_bit() -> None:
    p = BGParams(noise_sd=0.0)
    levels = np.array([1.0, 0.3, 0.0])
    batch = BGCircuit(p, n_envs=3)
    batch.reset(dopamine=levels, cortex=[[22.0, 20.0], [20.0, 20.0], [20.0, 24.0]])
    singles = [BGCircuit(p.replace(dopamine=d)) for d in levels]
    for s, c in zip(singles, ([22.0, 20.0], [20.0, 20.0], [20.0, 24.0]), strict=True):
        s.reset(cortex=c)
    batch.set_dbs(DBS(0.5))
    singles[2].set_dbs(DBS(0.5))
    for _ in range(30):
        out = batch.step(dbs_amplitude=[0.0, 0.0, 0.5])
        for e, s in enumerate(singles):
            assert np.array_equal(out[e], s.step()[0])
    for e, s in enumerate(singles):
        for name in RATE_NAMES:
            assert np.array_equal(batch.rates[name][e], s.rates[name][0])


def test_determinism_by_seed() -> None:
    a = simulate_bg(BGParams(dopamine=0.4), 1.0, DT, seed=5)[1]["STN"]
    b = simulate_bg(BGParams(dopamine=0.4), 1.0, DT, seed=5)[1]["STN"]
    c = simulate_bg(BGParams(dopamine=0.4), 1.0, DT, seed=6)[1]["STN"]
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    circ = BGCircuit(BGParams(), n_envs=2, seed=9)
    first = np.array([circ.step() for _ in range(5)])
    circ.reset(seed=9)
    assert np.array_equal(first, np.array([circ.step() for _ in range(5)]))


# ---------------------------------------------------------------------------------------------------------------------
# the GPi -> MLR map
def test_mlr_map_neutral_at_healthy_gpi_and_clipped_and_shaped() -> None:
    np.testing.assert_array_equal(mlr_command_from_gpi(74.0), [0.0, 10.0, 1.0, 0.0])  # gpi_ref
    out = mlr_command_from_gpi(np.full((5, 3), 182.0))  # one gpi_scale above
    assert out.shape == (5, 3, 4)
    np.testing.assert_allclose(out[0, 0], [0.0, 9.5, 0.6, 0.0])
    # the pattern term: a beta amplitude A adds pattern_gain * A spikes/s of effective inhibition
    p = MLRMapParams()
    np.testing.assert_allclose(mlr_command_from_gpi(74.0 - p.pattern_gain * 2.0, gpi_beta_power=2.0), [0, 10, 1, 0])
    with pytest.raises(ValueError, match="gpi_beta_power"):
        mlr_command_from_gpi(74.0, gpi_beta_power=-1.0)
    np.testing.assert_array_equal(mlr_command_from_gpi(1000.0), [0.0, 6.0, 0.0, 0.0])  # clipped to the ranges
    with pytest.raises(ValueError, match="gpi_rates"):
        mlr_command_from_gpi([70.0, math.nan])


def test_mlr_command_from_the_circuit_is_neutral_when_healthy_and_hypokinetic_and_variable_when_depleted() -> None:
    """Through the pattern-sensitive readout: the depleted command moves mostly by the GPi's beta pattern, which
    130-Hz DBS removes while it keeps the pallidal mean (measured alpha_MLR 1.00 healthy, 0.70 at dopamine 0.1, 0.92
    with DBS)."""
    cmds = {}
    for key, d, dbs in (("healthy", 1.0, None), ("depleted", OPERATING, None), ("dbs", OPERATING, DBS(0.5, 130.0))):
        circ = BGCircuit(BGParams(dopamine=d), dt=0.001, seed=0, band=(13.0, 30.0))
        circ.set_dbs(dbs)
        for _ in range(100):  # 2 s to settle
            circ.step()
        rows = []
        for _ in range(500):
            gpi = circ.step()[0, 0]
            rows.append(mlr_command_from_gpi(gpi, gpi_beta_power=circ.gpi_beta_power[0, 0]))
        cmds[key] = np.array(rows)
    h, dep, dbs = cmds["healthy"], cmds["depleted"], cmds["dbs"]
    np.testing.assert_allclose(h.mean(axis=0), [0.0, 10.0, 1.0, 0.0], atol=0.02)
    assert dep[:, 2].mean() < 0.8  # smaller movement
    assert dep[:, 1].mean() < 9.9  # slightly slower rhythm
    assert dep[:, 2].std() > 5.0 * h[:, 2].std()  # the waxing and waning beta passes into the command
    restored = (dbs[:, 2].mean() - dep[:, 2].mean()) / (1.0 - dep[:, 2].mean())
    assert restored >= 0.5  # 130 Hz restores at least half of the alpha_MLR deficit


def test_resetting_some_environments_leaves_the_others_running() -> None:
    p = BGParams(noise_sd=0.0, dopamine=0.0)
    batch = BGCircuit(p, n_envs=3)
    batch.reset(cortex=kick()(0.1))  # start off the equilibrium of the tonic cortex: all three oscillate
    for _ in range(10):
        batch.step(cortex=20.0)
    keep = batch.rates["GPi"][[0, 2]]
    batch.reset(envs=[1])  # env 1 back to its (unstable) equilibrium of the default cortex
    fresh = BGCircuit(p)
    other = BGCircuit(p, n_envs=1)
    other.reset(cortex=kick()(0.1))
    for _ in range(10):
        other.step(cortex=20.0)
    assert np.array_equal(keep[0], other.rates["GPi"][0])
    for _ in range(5):
        out = batch.step(cortex=20.0)
        assert np.array_equal(out[1], fresh.step(cortex=20.0)[0])
        assert np.array_equal(out[0], other.step(cortex=20.0)[0])
    with pytest.raises(ValueError, match="seed"):
        batch.reset(seed=1, envs=[0])


def test_cli_writes_the_validation_metrics(tmp_path):
    import json

    from nms_gym.cli import main

    assert main(["bg", "--out", str(tmp_path)]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())["metrics"]
    assert 13.0 <= m["beta_peak_hz"] <= 30.0 and m["selection_correct"] is True
    powers = m["beta_power"]
    assert powers[min(powers, key=float)] > 10 * powers[max(powers, key=float)] > m["beta_power_dbs"] / 1e6
    assert m["beta_power_dbs"] < 0.5 * powers[min(powers, key=float)]
    assert sorted(p.name for p in tmp_path.glob("*.png"))  # the figures
