"""The documentation site builds without a warning (MkDocs strict, the API from the docstrings), and every local link
of the README and the docs pages resolves."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_the_site_builds_strictly_with_the_api_reference(tmp_path) -> None:
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    out = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                         cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert "WARNING" not in out.stderr, out.stderr[-3000:]
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    for name in ("HipSwingV1Env", "DBSEnv", "WalkEnv", "simulate_bg", "TomlParams", "evaluate_policy"):
        assert name in api, name
    studies = (tmp_path / "site" / "studies" / "index.html").read_text()
    assert "The integrator" in studies and "ROS2-F" in studies


def test_every_local_link_of_the_readme_and_the_docs_resolves() -> None:
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), ROOT / "docs" / "bg" / "README.md",
             ROOT / "nms_gym" / "studies" / "README.md"]
    generated = {ROOT / "docs" / "studies.md"}  # (the studies' README, a page the site's hook adds)
    broken = []
    for page in pages:
        for m in re.finditer(r"\]\(([^)\s]+)\)", page.read_text()):
            url = m.group(1).split("#")[0]
            target = page.parent / url
            if url and not re.match(r"^(https?:|mailto:)", url) and not (target.exists() or target in generated):
                broken.append(f"{page.relative_to(ROOT)}: {url}")
    assert not broken, broken
