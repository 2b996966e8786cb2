"""First use: one visible line while the kernels compile, and ``nms-gym warmup`` compiling everything ahead."""

from __future__ import annotations

import logging

from nms_gym import _compile
from nms_gym.cli import main


def test_compilation_is_announced_once(monkeypatch, caplog):
    monkeypatch.setattr(_compile, "_announced", False)
    monkeypatch.setattr(_compile, "is_cached", lambda d: d != "missing")
    with caplog.at_level(logging.WARNING, logger="nms_gym"):
        _compile.announce_compilation("cached")
        assert caplog.records == []  # everything cached: silent
        _compile.announce_compilation("cached", "missing")
        _compile.announce_compilation("missing")
    assert len(caplog.records) == 1
    assert "compiling the simulation kernels on first use" in caplog.records[0].getMessage()
    assert "nms-gym warmup" in caplog.records[0].getMessage()


def test_warmup_command_compiles_every_kernel(capsys):
    assert main(["warmup", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "kernels ready in" in out
    from nms_gym.body import kernels as K

    # the whole model is compiled once per kind of call: a literal argument would add a specialisation (a full
    # compile of the model, 10-20 s cold), e.g. dyn_lane1 had three before the flags went through bool(). The
    # on-disk cache index lists every specialisation compiled for this source version, in any process.
    # (Tests that call a kernel with arguments of their own, e.g. a writable parameter vector, add theirs: the check
    # is that none is a literal's and that the package's own, read-only parameters have one each.)
    for kernel in (K.eval_lanes, K.eval_lane1, K.dyn_one, K.dyn_batch, K.equilibrium_lce_batch, K.simulate_body):
        sigs = [str(key[0]) for key in kernel._cache._cache_file._load_index()]
        assert sigs and not any("Literal[bool]" in s for s in sigs), (kernel.py_func.__name__, sigs)
        own = [s for s in sigs if "Array(float64, 1, 'C', True, aligned=True)" in s]
        assert len(own) == 1, (kernel.py_func.__name__, sigs)


def test_an_edited_kernel_never_runs_its_old_compiled_code(tmp_path):
    """A kernel that inlines a function of another module, in a copy of the package: after that module is edited,
    the kernel's result changes (numba keys a cache on the kernel's own file only; nms_gym keys it on every source).
    """
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    pkg = tmp_path / "nms_gym"
    shutil.copytree(Path(_compile.__file__).parent, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    (pkg / "_probe_a.py").write_text("import numba\n\n@numba.njit(cache=True, inline='always')\ndef f():\n"
                                     "    return 1.0\n")  # fmt: skip
    (pkg / "_probe_c.py").write_text("OFFSET = 1.0\n")  # a constant module (no numba) a kernel reads
    (pkg / "_probe_b.py").write_text("import numba\nfrom ._probe_a import f\nfrom ._probe_c import OFFSET\n\n"
                                     "@numba.njit(cache=True)\ndef g():\n    return f() + OFFSET\n")  # fmt: skip
    env = {k: v for k, v in __import__("os").environ.items() if k != "NUMBA_CACHE_DIR"}

    def run() -> str:
        code = "import nms_gym, numba; from nms_gym._probe_b import g; print(g(), numba.config.CACHE_DIR)"
        out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                             check=True)  # fmt: skip
        return out.stdout.split()

    first = run()
    assert first[0] == "2.0" and first[1].startswith(str(pkg / "__pycache__" / "numba-"))
    assert run() == first  # the same sources: the same cache folder, loaded
    (pkg / "_probe_a.py").write_text((pkg / "_probe_a.py").read_text().replace("return 1.0", "return 5.0"))
    second = run()
    assert second[0] == "6.0" and second[1] != first[1]
    (pkg / "_probe_c.py").write_text("OFFSET = 3.0\n")  # a global frozen into the kernel at compile time
    third = run()
    assert third[0] == "8.0" and third[1] not in (first[1], second[1])
    cli = pkg / "cli.py"  # no kernel depends on the CLI: its edit keeps the compiled kernels
    cli.write_text(cli.read_text() + "\n# an edit\n")
    assert run() == third
