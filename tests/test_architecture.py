"""The package's layering, checked on its source: imports run one way, private modules stay private, no circles.

Layers, lowest first (a module may import its own layer and the layers below it, never a higher one):

=====  ==========================================================================================================
rank   modules
=====  ==========================================================================================================
0      foundation: ``_config``, ``_vmath``, ``_borrow``, ``_structs``, ``_compile``, ``_limits``,
       ``signals``, ``metrics``, ``gait``
1      ``body`` (physics), ``neural`` (spinal neurons), ``bg`` (basal ganglia) — none knows the others
2      ``loop`` (composes body and neural), ``render`` (draws a body) — neither knows the other
3      ``impairments``, ``tasks`` (both act on a loop; neither knows the other)
4      ``upper`` (the basal ganglia between the agent and the CPGs), ``engine`` (composes a task, a loop,
       impairments and an upper controller)
5      ``envs`` (the Gymnasium adapters over the engine)
6      ``evaluation`` (policies and their evaluation on the envs)
7      ``studies`` (the paper's experiment, the walking runs, the BG validation: runs of the library)
8      ``cli`` (the command line, which runs the studies)
=====  ==========================================================================================================

The library is ranks 0–6: it never imports a study, and no study module is imported by anything but the studies and
the command line.

A private module ``nms_gym.a._x`` may be imported only from inside ``nms_gym.a``; the top-level private utilities
(``nms_gym._config`` …) from anywhere in the package. Every import counts, including those inside functions.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "nms_gym"
RANKS = {
    "_config": 0, "_vmath": 0, "_borrow": 0, "_structs": 0, "_compile": 0, "_limits": 0, "signals": 0,
    "metrics": 0,
    "gait": 0,
    "body": 1, "neural": 1, "bg": 1,
    "loop": 2, "render": 2,
    "impairments": 3, "tasks": 3,
    "upper": 4, "engine": 4,
    "envs": 5,
    "evaluation": 6,
    "studies": 7,
    "cli": 8,
}  # fmt: skip
# same rank, must not import each other
SIBLINGS_APART = ({"body", "neural", "bg"}, {"loop", "render"}, {"impairments", "tasks"})


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> list[str]:
    """The nms_gym modules ``path`` imports (absolute names)."""
    mod = _module_name(path)
    pkg = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names if a.name.split(".")[0] == "nms_gym"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "nms_gym":
                continue
            # `from pkg import submodule` imports the submodule
            for a in node.names:
                sub = PKG.parent / Path(*f"{target}.{a.name}".split("."))
                out.append(f"{target}.{a.name}" if sub.with_suffix(".py").is_file() or sub.is_dir() else target)
    return out


MODULES = {_module_name(p): p for p in sorted(PKG.rglob("*.py"))}
GRAPH = {m: sorted(set(_imports(p))) for m, p in MODULES.items()}


def _top(mod: str) -> str:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_every_top_level_module_has_a_rank():
    tops = {_top(m) for m in MODULES} - {""}
    assert tops <= set(RANKS), f"modules without a layer: {sorted(tops - set(RANKS))}"


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_imports_run_one_way(mod):
    me = _top(mod)
    if not me:
        return  # nms_gym/__init__.py registers the envs: it may import anything
    for dep in GRAPH[mod]:
        other = _top(dep)
        if not other or other == me:
            continue
        assert RANKS[other] <= RANKS[me], f"{mod} (layer {RANKS[me]}) imports the higher layer {dep}"
        for group in SIBLINGS_APART:
            assert not (me in group and other in group), f"{mod} imports its sibling {dep}"


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_private_modules_stay_private(mod):
    for dep in GRAPH[mod]:
        parts = dep.split(".")
        for k, part in enumerate(parts[2:], start=2):  # nms_gym.<pkg>._private (top-level _utilities are shared)
            if part.startswith("_") and part != "__init__":
                owner = ".".join(parts[:k])
                assert mod == owner or mod.startswith(owner + "."), f"{mod} imports {dep}, private to {owner}"


def test_no_import_circle():
    # module-level view: a module depends on the modules it names (a package on its __init__)
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        path.append(m)
        for d in GRAPH.get(m, []):
            d = d if d in GRAPH else d.rsplit(".", 1)[0]
            if d == m or d not in GRAPH or m.startswith(d + ".") or d == "nms_gym":
                continue  # a package importing its own submodules, or a submodule its parent package
            if state.get(d) == 1:
                raise AssertionError("import circle: " + " -> ".join([*path[path.index(d) :], d]))
            if d not in state:
                visit(d)
        path.pop()
        state[m] = 2

    for m in GRAPH:
        if m not in state:
            visit(m)


def test_the_library_never_imports_a_study():
    """Ranks 0–6 (and ``nms_gym/__init__.py``) import nothing of ``nms_gym.studies``, at module level or inside a
    function; the studies are imported only by themselves and the command line."""
    library = [m for m in MODULES if _top(m) not in ("studies", "cli")]
    assert "nms_gym" in library and "nms_gym.engine" in library and len(library) > 40
    for mod in library:
        bad = [d for d in GRAPH[mod] if d == "nms_gym.studies" or d.startswith("nms_gym.studies.")]
        assert not bad, f"{mod} (library) imports the studies {bad}"
    assert any(d.startswith("nms_gym.studies") for d in GRAPH["nms_gym.cli"])  # (the check sees the imports)
