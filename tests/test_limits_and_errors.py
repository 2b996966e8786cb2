"""Runs of any length are refused before they exhaust the machine, user errors are clean errors naming the argument
(the API: ValueError; the CLI: one ``error:`` line, exit 2, before anything runs), and Ctrl-C ends a CLI run with
exit 130, no traceback and what was measured so far written as partial (issue 28)."""

from __future__ import annotations

import json
import resource
import time

import gymnasium as gym
import numpy as np
import pytest

from nms_gym import _limits
from nms_gym._config import ConfigError
from nms_gym._limits import RecordingTooLarge
from nms_gym.bg import BGCircuit, BGParams, simulate_bg
from nms_gym.body import Gait2de, simulate
from nms_gym.cli import main
from nms_gym.loop import ClosedLoop
from nms_gym.neural import CPGParams, simulate_cpg
from nms_gym.studies.paper import HipSwingExperiment
from nms_gym.studies.walking import WalkExperiment, simulate_walk


def _zero(t: float) -> np.ndarray:
    return np.zeros(16)


# ---- bounded runs: refused up front, with the estimate --------------------------------------------------------------
HUGE_RUNS = {
    "walk 1e9 s": (lambda: simulate_walk(WalkExperiment(duration_s=1e9)), r"duration_s = 1e\+09 s .* TiB"),
    "walk 1e5 s": (lambda: simulate_walk(WalkExperiment(duration_s=1e5)), r"duration_s = 100000 s .* GiB"),
    "reproduce": (lambda: HipSwingExperiment(duration=1e9), r"HipSwingExperiment: duration = 1e\+09 s"),
    "closed loop": (lambda: ClosedLoop().simulate(1e7), r"ClosedLoop.simulate: t_end = 1e\+07 s"),
    "body": (lambda: simulate(Gait2de(), Gait2de().initial_state(), _zero, 1e9), r"simulate: t_end = 1e\+09 s"),
    "cpg": (lambda: simulate_cpg(CPGParams(), t_end=1e9), r"simulate_cpg: t_end - t0 = 1e\+09 s"),
    "bg": (lambda: simulate_bg(BGParams(), t_end=1e5, dt=5e-4), r"simulate_bg: t_end = 100000 s at dt = 0.0005 s"),
}  # fmt: skip


@pytest.mark.parametrize("case", HUGE_RUNS, ids=list(HUGE_RUNS))
def test_a_recording_beyond_the_limit_is_refused_before_it_is_allocated(case):
    run, message = HUGE_RUNS[case]
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    with pytest.raises(RecordingTooLarge, match=message) as info:
        run()
    assert "recording limit" in str(info.value) and _limits.LIMIT_ENV_VAR in str(info.value)
    assert time.perf_counter() - t0 < 30.0  # (refused, not run: generous for a cold kernel cache)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200_000  # kB: nothing large was touched


def test_the_limit_is_set_by_the_environment_and_checked(monkeypatch):
    monkeypatch.setenv(_limits.LIMIT_ENV_VAR, "0.001")  # 1 MiB: a 10-s walk (about 4.4 MB) is refused
    with pytest.raises(RecordingTooLarge, match=r"above the 1.0 MiB recording limit"):
        simulate_walk(WalkExperiment(duration_s=10.0))
    monkeypatch.setenv(_limits.LIMIT_ENV_VAR, "lots")
    with pytest.raises(ValueError, match=r"NMS_GYM_MAX_RECORDING_GB: expected a positive number of GiB, got 'lots'"):
        _limits.recording_limit()
    monkeypatch.delenv(_limits.LIMIT_ENV_VAR)
    assert _limits.recording_limit() == 2 * 1024**3


def test_episode_traces_are_bounded():
    with pytest.raises(ValueError, match=r"episode_steps: expected None or an integer in \[1, 10,000,000\]"):
        gym.make("nms_gym/HipSwing-v1", episode_steps=10**12)


# ---- clean errors naming the argument (the API) ---------------------------------------------------------------------
API_ERRORS = {
    "walk network 5": (lambda: WalkExperiment(network=5), "WalkExperiment.network"),
    "walk network None": (lambda: WalkExperiment(network=None), "WalkExperiment.network"),
    "walk network ''": (lambda: WalkExperiment(network=""), "WalkExperiment.network"),
    "walk duration True": (lambda: WalkExperiment(duration_s=True), "WalkExperiment.duration_s"),
    "walk sample_dt True": (lambda: WalkExperiment(sample_dt=True), "WalkExperiment.sample_dt"),
    "walk alpha True": (lambda: WalkExperiment(alpha_mlr=True), "WalkExperiment.alpha_mlr"),
    "walk push before 0": (lambda: WalkExperiment(pushes=((-1.0, 100.0, 0.1),)), r"pushes\[0\]: its time"),
    "walk push after end": (lambda: WalkExperiment(duration_s=10.0, pushes=((12.0, 100.0, 0.1),)),
                            r"pushes\[0\]: its time must be in \[0, duration_s = 10\)"),
    "walk settle beyond": (lambda: WalkExperiment(duration_s=10.0, settle_s=20.0), "WalkExperiment.settle_s"),
    "walk shorter than a sample": (lambda: WalkExperiment(duration_s=0.001), r"duration_s: expected at least one"),
    "walk missing file": (lambda: WalkExperiment(network="/nonexistent.toml").config(),
                          r"/nonexistent.toml: no such file"),
    "bg cortex 1e9": (lambda: BGParams(cortex_rate=1e9), r"BGParams.cortex_rate: must be at most 1000"),
    "bg delay 0.5 s": (lambda: BGParams(T_SG=0.5), r"BGParams.T_SG: a transmission delay"),
    "bg missing file": (lambda: BGParams.from_toml("/nonexistent.toml"), r"/nonexistent.toml: no such file"),
    "simulate_bg cortex -50": (lambda: simulate_bg(BGParams(), t_end=0.01, dt=5e-4, cortex=-50.0),
                               r"cortex: rates must lie"),
    "simulate_bg cortex 'abc'": (lambda: simulate_bg(BGParams(), t_end=0.01, dt=5e-4, cortex="abc"),
                                 r"^cortex: expected"),
    "simulate_bg seed -1": (lambda: simulate_bg(BGParams(), t_end=0.01, dt=5e-4, seed=-1), r"^seed: expected None or"),
    "circuit seed 'x'": (lambda: BGCircuit(BGParams(), seed="x"), r"^seed: expected None or an integer"),
    "body complex x": (lambda: Gait2de().dynamics(Gait2de().initial_state() + 0j, np.zeros(16)),
                       r"^x: expected real numbers, got complex128"),
    "body string x": (lambda: Gait2de().dynamics("abc", np.zeros(16)), r"^x: expected real numbers"),
    "body string M": (lambda: Gait2de().dynamics(Gait2de().initial_state(), np.zeros(16), ["a"] * 9),
                      r"^M: expected real numbers"),
    "simulate t_end True": (lambda: simulate(Gait2de(), Gait2de().initial_state(), _zero, True), r"^t_end: expected"),
    "simulate complex x0": (lambda: simulate(Gait2de(), Gait2de().initial_state() + 0j, _zero, 0.01),
                            r"^x0: expected real numbers"),
    "loop t_end True": (lambda: ClosedLoop().simulate(True), r"^t_end: expected"),
    "impairment 'tremor:'": (lambda: gym.make("nms_gym/HipSwing-v1", impairments=["tremor:"]),
                             r"impairments: 'tremor:' names no severity"),
    "task as a string": (lambda: gym.make("nms_gym/HipSwing-v1", task="w_period=1"), r"^task: expected a mapping"),
}  # fmt: skip


@pytest.mark.parametrize("case", API_ERRORS, ids=list(API_ERRORS))
def test_bad_input_is_a_value_error_naming_the_argument(case):
    make, message = API_ERRORS[case]
    with pytest.raises(ValueError, match=message):
        make()


def test_a_network_file_that_cannot_be_read_names_the_file(tmp_path):
    binary = tmp_path / "net.toml"
    binary.write_bytes(b"\xff\xfe\x00binary")
    for path, message in ((binary, "not a UTF-8 text file"), (tmp_path, "is a directory")):
        with pytest.raises(ConfigError, match=message) as info:
            WalkExperiment(network=str(path) + ("" if path.suffix else "/")).config()
        assert str(path) in str(info.value)


# ---- the CLI: one error line, exit 2, before anything runs ----------------------------------------------------------
def _cli_error(capsys, argv: list[str], message: str) -> str:
    t0 = time.perf_counter()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "error:" in err and message in err, err
    assert time.perf_counter() - t0 < 20.0  # (refused up front, not after a run)
    return err


def test_cli_user_errors_are_one_line_exit_2_before_any_run(tmp_path, capsys):
    out = tmp_path / "out"
    walk = ["walk", "--out", str(out), "--quick"]
    _cli_error(capsys, [*walk, "--network", "/nonexistent.toml"], "/nonexistent.toml: no such file")
    _cli_error(capsys, [*walk, "--network", str(tmp_path) + "/"], "is a directory")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00")
    _cli_error(capsys, [*walk, "--network", str(tmp_path / "bin.toml")], "bin.toml: not a UTF-8 text file")
    _cli_error(capsys, [*walk, "--duration", "1e9"], "recording limit")
    _cli_error(capsys, [*walk, "--duration", "nan"], "--duration")
    _cli_error(capsys, ["walk", "--out", str(out), "--sweep-sigma-s", "nan"], "--sweep-sigma-s")
    assert not any(out.iterdir())  # nothing was run or written
    afile = tmp_path / "a_file"
    afile.write_text("x")
    _cli_error(capsys, [*["walk", "--out", str(afile), "--quick"]], "exists and is not a directory")
    _cli_error(capsys, ["bg", "--out", ""], "--out: expected a directory path")
    _cli_error(capsys, ["reproduce", "--out", str(afile)], "exists and is not a directory")
    _cli_error(capsys, ["reproduce", "--out", str(out), "--duration", "1e9"], "recording limit")
    _cli_error(capsys, ["walk", "--out", "/proc/nms_gym_cannot_write", "--quick"], "is not a writable directory")


# ---- Ctrl-C: exit 130, no traceback, the measured part written as partial ------------------------------------------
def _interrupt_after(monkeypatch, calls: int) -> None:
    from nms_gym.engine import Engine

    real = Engine.advance_command
    count = [0]

    def advance(self, command):
        count[0] += 1
        if count[0] == calls:
            raise KeyboardInterrupt
        return real(self, command)

    monkeypatch.setattr(Engine, "advance_command", advance)


def test_ctrl_c_keeps_the_walk_recorded_so_far(monkeypatch):
    _interrupt_after(monkeypatch, 401)
    run = simulate_walk(WalkExperiment(duration_s=20.0))
    assert run.interrupted and not run.fell and run.walked_s == pytest.approx(2.0)
    assert run.t.shape == (401,) and np.all(np.isfinite(run.x))


def test_ctrl_c_ends_a_cli_walk_with_130_and_a_partial_metrics_file(monkeypatch, tmp_path, capsys):
    _interrupt_after(monkeypatch, 3 + 1200)  # the compile run (2 steps), then 6 s of a 20-s walk
    assert main(["walk", "--out", str(tmp_path), "--quick", "--duration", "20"]) == 130
    err = capsys.readouterr().err
    assert "Traceback" not in err and "interrupted at t = 6.00 s of 20 s" in err and "(partial)" in err
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["partial"] is True and doc["interrupted_at_s"] == pytest.approx(6.0)
    assert doc["metrics"]["walked_s"] == pytest.approx(6.0) and doc["metrics"]["n_strides"] >= 0


def test_ctrl_c_during_a_reproduction_writes_what_it_reached(monkeypatch, tmp_path, capsys):
    from nms_gym.loop import closed_loop

    real = closed_loop.ClosedLoop.advance
    count = [0]

    def advance(self, *a, **k):
        count[0] += 1
        if count[0] == 11 + 2001 + 1500:  # (the compile run, the 2-s limit-cycle run, 1.5 s of the speed step)
            raise KeyboardInterrupt
        return real(self, *a, **k)

    monkeypatch.setattr(closed_loop.ClosedLoop, "advance", advance)
    argv = ["reproduce", "--out", str(tmp_path), "--no-progress", "--duration", "4", "--step-time", "2",
            "--cycle-duration", "2", "--probe-duration", "2"]  # fmt: skip
    assert main(argv) == 130
    err = capsys.readouterr().err
    assert "Traceback" not in err and "interrupted; wrote" in err
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["partial"] is True and doc["interrupted_during"] == "the speed-step run (the second)"
    assert doc["speed_step_run_reached_s"] == pytest.approx(1.5, abs=0.01)


def test_an_episode_trace_beyond_the_limit_is_refused_and_grows_geometrically():
    with pytest.raises(RecordingTooLarge, match=r"the episode trace: episode_steps = 10,000,000 for 64 env\(s\)"):
        gym.make_vec("nms_gym/Walk-v0", num_envs=64, vectorization_mode="vector_entry_point", max_episode_steps=10**7)
    from nms_gym.tasks._swing import grown_capacity

    assert grown_capacity(10_000, 10_001, 1024) == 20_000  # doubled, not one chunk more
    assert grown_capacity(1024, 5000, 1024) == 8192
    env = gym.make("nms_gym/HipSwing-v1")  # (1000 steps preallocated: the registered episode length)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, dtype=np.float32)
    sizes = set()
    with pytest.warns(UserWarning, match="past episode_steps = 1000"):  # (stepping on past the registered length)
        for _ in range(3000):
            env.step(a)
            sizes.add(env.unwrapped.engine.task.kernel_state.trace.shape[1])
    assert sorted(sizes) == [1001, 2025, 4049]  # two growths in 3000 steps (one per 1024 steps before)
