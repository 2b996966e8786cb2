"""Shared helpers of the benchmark scripts: machine description, load average, verdicts."""

from __future__ import annotations

import json
import os
import platform
import sys
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing


def loadavg() -> list[float] | None:
    """The 1/5/15-minute load averages (a busy machine makes every number below pessimistic)."""
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return None


def verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def machine_info(**extra: object) -> dict:
    """CPU model, cores, library versions and the load average at the start; ``extra`` entries are added."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        usable = os.cpu_count()
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "cores_usable": usable,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        **extra,
        "platform": platform.platform(),
        "loadavg_start": loadavg(),
    }


def finish(R: dict, text: str, json_path: str | None) -> int:
    """Print the report and, if asked, write every number (keys made JSON-safe) to ``json_path``."""
    print()
    print(text)
    if json_path:
        with open(json_path, "w") as f:
            json.dump(R, f, indent=2, default=str)
        print(f"\nwrote {json_path}")
    return 0
