"""Shared fixtures: the reference data in ../shared/reference (beside the repository, in CI too)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_CANDIDATES = (ROOT / "shared" / "reference", ROOT.parent / "shared" / "reference")


def reference_dir() -> Path:
    for p in SHARED_CANDIDATES:
        if p.is_dir():
            return p
    pytest.skip("shared/reference (gait2de reference data) not found beside the repository")


def read_reference_csv(name: str) -> tuple[list[str], np.ndarray, list[str]]:
    """(column names, numeric table without the first column, first column as strings)."""
    path = reference_dir() / name
    lines = [ln for ln in path.read_text().splitlines() if ln and not ln.startswith("#")]
    header = lines[0].split(",")
    rows = [ln.split(",") for ln in lines[1:]]
    first = [r[0] for r in rows]
    data = np.array([[float(v) for v in r[1:]] for r in rows])
    return header[1:], data, first


@pytest.fixture(scope="session")
def reference_vectors():
    return read_reference_csv("gait2de_reference_vectors.csv")


@pytest.fixture(scope="session")
def walking_result21():
    return read_reference_csv("gait2de_walking_result21.csv")
