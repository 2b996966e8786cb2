"""numba's cache, keyed on the package's sources, and making the first use visible.

**No stale kernels.** numba keys each cached kernel on its own source file's time stamp only: a kernel that inlines
a function of another module keeps running the old compiled copy after that module is edited. :func:`configure_cache`
(run by ``import nms_gym`` before any kernel module is imported) points numba's cache at a folder named by a hash of
the contents of every source file a compiled kernel may depend on (:func:`kernel_sources`: the modules that
import numba and every package module they import, transitively; ``nms_gym/__pycache__/numba-<hash>``, or
``$NUMBA_CACHE_DIR/nms_gym-<hash>`` where that is set): any edit of such a source, a kernel's, a module it inlines
or one whose constants it reads, is a new folder and so a fresh compile; the same sources reuse their compiled
kernels, and an edit of the envs, the CLI or the plotting leaves them in place. Older folders are pruned
(the newest :data:`KEEP_CACHES` stay).

:func:`announce_compilation` logs one line (logger ``nms_gym``, level WARNING, so it shows without any logging set
up) the first time in a process that a kernel is about to be compiled rather than loaded from the cache, with the
expected duration; ``nms-gym warmup`` (:func:`nms_gym.cli.warm_up`) compiles everything ahead.
"""

from __future__ import annotations

import ast
import hashlib
import json
import logging
import os
import shutil
import time
from pathlib import Path
from typing import Any

__all__ = ["FIRST_COMPILE_S", "KEEP_CACHES", "announce_compilation", "configure_cache", "is_cached", "kernel_sources",
           "quiet_compilation", "source_hash"]

KEEP_CACHES = 3
"""Cache folders of other source versions kept beside the current one (the newest; the rest are removed)."""
_PACKAGE = Path(__file__).resolve().parent


def _module_file(root: Path, parts: list[str]) -> Path | None:
    path = root.joinpath(*parts)
    if (path / "__init__.py").is_file():
        return path / "__init__.py"
    return path.with_suffix(".py") if path.with_suffix(".py").is_file() else None


def _package_imports(root: Path, path: Path) -> tuple[bool, set[Path]]:
    """Whether the module at ``path`` imports numba, and the package's modules it imports (parsed, not run)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    package = parts[:-1]
    uses_numba, found = False, set()
    for node in ast.walk(ast.parse(path.read_bytes(), filename=str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                top, *rest = alias.name.split(".")
                uses_numba |= top == "numba"
                if top == root.name:
                    found.add(_module_file(root, rest))
        elif isinstance(node, ast.ImportFrom):
            module = (node.module or "").split(".") if node.module else []
            if node.level:
                base = package[: len(package) - node.level + 1] + module
            elif module and module[0] == root.name:
                base = module[1:]
            else:
                uses_numba |= bool(module) and module[0] == "numba"
                continue
            found.add(_module_file(root, base))
            found.update(_module_file(root, [*base, alias.name]) for alias in node.names)  # submodules imported
    found.discard(None)
    return uses_numba, found


_MEMO = "nms_gym_kernel_sources.json"  # (in the package's __pycache__: the import graph of one source version)


def kernel_sources(root: Path = _PACKAGE) -> list[Path]:
    """The source files whose contents compiled code may depend on: every module of the package that imports
    numba (the kernels), and every package module those import, transitively (the constants, tables and helpers a
    kernel reads at compile time). The rest (the envs, the CLI, plotting) cannot change a compiled kernel.

    Parsing the sources takes about 0.3 s, so the answer is kept in ``__pycache__`` under a hash of every source
    (any edit re-parses; an unwritable install parses at each import)."""
    files = sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)
    digest = hashlib.sha256()
    for path in files:
        digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    key = digest.hexdigest()
    memo = root / "__pycache__" / _MEMO
    try:
        data = json.loads(memo.read_text())
        if data.get("key") == key:
            return [root / rel for rel in data["files"]]
    except (OSError, ValueError, TypeError, KeyError):
        pass
    modules = {p: _package_imports(root, p) for p in files}
    todo = [p for p, (uses_numba, _) in modules.items() if uses_numba]
    seen: set[Path] = set()
    while todo:
        path = todo.pop()
        if path not in seen:
            seen.add(path)
            todo.extend(q for q in modules[path][1] if q in modules and q not in seen)
    out = sorted(seen)
    try:
        memo.parent.mkdir(exist_ok=True)
        memo.write_text(json.dumps({"key": key, "files": [str(p.relative_to(root)) for p in out]}))
    except OSError:  # a read-only install
        pass
    return out


def source_hash(root: Path = _PACKAGE) -> str:
    """SHA-256 (first 16 hex digits) of :func:`kernel_sources`: their paths and bytes."""
    h = hashlib.sha256()
    for path in kernel_sources(root):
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

FIRST_COMPILE_S = (30, 75)
"""s, how long the first compilation of the kernels one env needs takes on a 2-core x86-64 machine (measured from a
cold cache, 2026-12-24: 33-39 s to the first reset of HipSwing-v1, 70 s to Walk-v0's; ``nms-gym warmup``, every
kernel: about 2.5 min)."""
SLOW_COMPILE_S = 1.0
"""s, a kernel whose compilation takes longer than this is logged as it finishes (the progress of a cold start)."""
_announced = False
_quiet = False


def is_cached(dispatcher: Any) -> bool:
    """Whether numba's on-disk cache holds an index for ``dispatcher`` (True when that cannot be told)."""
    try:
        return os.path.exists(dispatcher._cache._cache_file._index_path)
    except AttributeError:  # pragma: no cover - another numba layout: say nothing rather than guess
        return True


class _CompileProgress:
    """numba compile events -> one log line per slow nms_gym kernel (its name, its time, the time since the first)."""

    def __init__(self) -> None:
        from numba.core import event

        class Listener(event.Listener):
            def on_start(inner, ev: Any) -> None:
                self._starts.append(time.perf_counter())

            def on_end(inner, ev: Any) -> None:
                t0 = self._starts.pop() if self._starts else time.perf_counter()
                fn = getattr(ev.data.get("dispatcher"), "py_func", None)
                took = time.perf_counter() - t0
                module = getattr(fn, "__module__", None) or ""
                if not module.startswith("nms_gym") or took < SLOW_COMPILE_S or _quiet:
                    return
                self.count += 1
                logging.getLogger("nms_gym").warning(
                    "nms_gym: compiled %s (%d) in %.0f s; %.0f s since the start", fn.__qualname__, self.count,
                    took, time.perf_counter() - self.first)  # fmt: skip

        self._starts: list[float] = []
        self.count = 0
        self.first = time.perf_counter()
        event.register("numba:compile", Listener())


def announce_compilation(*dispatchers: Any) -> None:
    """Log once per process if any of ``dispatchers`` has no cache yet (it is about to compile), and from then on one
    line per slow kernel compiled (:class:`_CompileProgress`). Silent inside :func:`quiet_compilation`."""
    global _announced
    if _announced or all(is_cached(d) for d in dispatchers):
        return
    _announced = True
    _CompileProgress()
    if _quiet:
        return
    lo, hi = FIRST_COMPILE_S
    logging.getLogger("nms_gym").warning(
        "nms_gym: compiling the simulation kernels on first use (about %d-%d s, once per machine: numba caches them; "
        "`nms-gym warmup` compiles everything ahead)",
        lo,
        hi,
    )


def quiet_compilation(quiet: bool = True) -> None:
    """Switch the first-use notices off (``nms-gym warmup`` reports its own progress) or back on."""
    global _quiet
    _quiet = quiet
