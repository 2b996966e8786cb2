"""MkDocs hooks of the documentation site (mkdocs.yml): the runnable snippets of docs/*.md carry test attributes on
their fences (```python test=ids requires=...), which tests/test_ecosystem.py reads; the site shows plain fences."""

from __future__ import annotations

import re

_FENCE = re.compile(r"^(\s*```[\w+-]+)[ \t]+[^\n`]*$", re.M)


def on_page_markdown(markdown: str, **_kwargs: object) -> str:
    """Drop the attributes after a fence's language."""
    return _FENCE.sub(r"\1", markdown)
