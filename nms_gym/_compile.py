"""numba's cache, keyed on the package's sources, and making the first use visible.

**No stale kernels.** numba keys each cached kernel on its own source file's time stamp only: a kernel that inlines
a function of another module keeps running the old compiled copy after that module is edited. :func:`configure_cache`
(run by ``import nms_gym`` before any kernel module is imported) points numba's cache at a folder named by a hash of
the contents of every source file of the package (``nms_gym/__pycache__/numba-<hash>``, or
``$NUMBA_CACHE_DIR/nms_gym-<hash>`` where that is set): any edit of any source, a kernel's or a module it inlines,
is a new folder and so a fresh compile; the same sources reuse their compiled kernels. Older folders are pruned
(the newest :data:`KEEP_CACHES` stay).

:func:`announce_compilation` logs one line (logger ``nms_gym``, level WARNING, so it shows without any logging set
up) the first time in a process that a kernel is about to be compiled rather than loaded from the cache, with the
expected duration; ``nms-gym warmup`` (:func:`nms_gym.cli.warm_up`) compiles everything ahead.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
from pathlib import Path
from typing import Any

__all__ = ["FIRST_COMPILE_S", "KEEP_CACHES", "announce_compilation", "configure_cache", "is_cached", "source_hash"]

KEEP_CACHES = 3
"""Cache folders of other source versions kept beside the current one (the newest; the rest are removed)."""
_PACKAGE = Path(__file__).resolve().parent


def source_hash(root: Path = _PACKAGE) -> str:
    """SHA-256 (first 16 hex digits) of the package's sources: every ``.py`` file under ``root``, path and bytes."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        h.update(str(path.relative_to(root)).encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def configure_cache() -> Path | None:
    """Set ``numba.config.CACHE_DIR`` to the folder of this source version (module docstring) and prune old ones;
    returns it (None where it cannot be made: numba then caches as it would)."""
    import numba

    user = os.environ.get("NUMBA_CACHE_DIR")
    parent = Path(user) if user else _PACKAGE / "__pycache__"
    prefix = "nms_gym-" if user else "numba-"
    folder = parent / f"{prefix}{source_hash()}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:  # a read-only install: numba's own locators apply
        return None
    numba.config.CACHE_DIR = str(folder)
    try:
        old = sorted((p for p in parent.glob(f"{prefix}*") if p.is_dir() and p != folder),
                     key=lambda p: p.stat().st_mtime, reverse=True)  # fmt: skip
        for p in old[KEEP_CACHES:]:
            shutil.rmtree(p, ignore_errors=True)
    except OSError:  # pragma: no cover - another process pruning at once
        pass
    return folder

FIRST_COMPILE_S = (60, 120)
"""s, how long the first compilation of the closed loop and engine kernels takes on a 2-core x86-64 machine."""
_announced = False


def is_cached(dispatcher: Any) -> bool:
    """Whether numba's on-disk cache holds an index for ``dispatcher`` (True when that cannot be told)."""
    try:
        return os.path.exists(dispatcher._cache._cache_file._index_path)
    except AttributeError:  # pragma: no cover - another numba layout: say nothing rather than guess
        return True


def announce_compilation(*dispatchers: Any) -> None:
    """Log once per process if any of ``dispatchers`` has no cache yet (it is about to compile)."""
    global _announced
    if _announced or all(is_cached(d) for d in dispatchers):
        return
    _announced = True
    lo, hi = FIRST_COMPILE_S
    logging.getLogger("nms_gym").warning(
        "nms_gym: compiling the simulation kernels on first use (about %d-%d s, once per machine: numba caches them; "
        "`nms-gym warmup` compiles everything ahead)",
        lo,
        hi,
    )
