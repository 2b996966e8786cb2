"""MkDocs hooks of the documentation site (mkdocs.yml): the runnable snippets of docs/*.md carry test attributes on
their fences (```python test=ids requires=...), which tests/test_ecosystem.py reads; the site shows plain fences. The
studies' README (``nms_gym/studies/README.md``, beside the code it describes) is a page of the site, ``studies.md``."""

from __future__ import annotations

import re
from pathlib import Path

from mkdocs.structure.files import File

_STUDIES = Path(__file__).resolve().parents[2] / "nms_gym" / "studies" / "README.md"


def on_files(files, config, **_kwargs):  # noqa: ANN001, ANN201 (MkDocs' hook signature)
    """Add the studies' README as the page ``studies.md``."""
    files.append(File.generated(config, "studies.md", content=_STUDIES.read_text()))
    return files

_FENCE = re.compile(r"^(\s*```[\w+-]+)[ \t]+[^\n`]*$", re.M)


def on_page_markdown(markdown: str, **_kwargs: object) -> str:
    """Drop the attributes after a fence's language."""
    return _FENCE.sub(r"\1", markdown)
