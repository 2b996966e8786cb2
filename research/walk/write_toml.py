"""Write a tuned parameter set (the JSON of a tune.py "x = {...}" line) into nms_gym/loop/walk.toml, keeping its
comments and tags: values are replaced in place (both legs), missing keys are inserted after the table header.
Run: .venv/bin/python research/walk/write_toml.py x.json [out.toml]  (default: walk.toml itself)"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Iterator
from pathlib import Path

from tune import PARAMS, synapse_param

PATH = Path(__file__).resolve().parents[2] / "nms_gym" / "loop" / "walk.toml"


def _number(v: float) -> str:
    """4 significant digits, always a TOML float (0.0, not 0)."""
    text = f"{v:.4g}"
    return text if any(c in text for c in ".en") else text + ".0"


def _walk(lines: list[str]) -> Iterator[tuple[str, str, str | None, str | None]]:
    """(line, code without comment, CPG name, sub-table) of each line: the sub-table is "params", "flexor", ... in a
    [[cpgs]] block, "syn" in a [[synapses]] block, None elsewhere."""
    cpg = table = None
    for line in lines:
        code = line.split("#", 1)[0].strip()
        if code == "[[cpgs]]":
            cpg, table = None, None
        elif code == "[[synapses]]":
            cpg, table = None, "syn"
        elif code.startswith("[cpgs."):
            table = code[6:-1]
        elif code.startswith("["):
            cpg, table = None, None
        elif table is None and "=" in code and code.split("=", 1)[0].strip() == "name":
            cpg = code.split("=", 1)[1].strip().strip('"')
        yield line, code, cpg, table


def main() -> None:
    x = json.loads(Path(sys.argv[1]).read_text())
    out_path = Path(sys.argv[2]) if len(sys.argv) > 2 else PATH
    lines = PATH.read_text().splitlines()
    todo = {}
    for name, path, _, _ in PARAMS:
        if name in x:
            if path == ("cmd", "sigma_s"):
                for joint in ("hip", "knee", "ankle"):
                    todo[(joint, "params", "sigma_s")] = x[name]
            else:
                todo[path] = x[name]
    present: dict[tuple[str, str], set[str]] = {}  # the keys each (CPG, sub-table) has
    for _, code, cpg, table in _walk(lines):
        if cpg and table not in (None, "syn") and "=" in code:
            present.setdefault((cpg, table), set()).add(code.split("=", 1)[0].strip())
    out: list[str] = []
    syn: dict[str, str] = {}
    for line, code, cpg, table in _walk(lines):
        if code.startswith("[cpgs."):
            out.append(line)
            joint = (cpg or "")[2:]
            for (j, t, k), v in ((p, v) for p, v in todo.items() if len(p) == 3):
                if j == joint and t == table and k not in present.get((cpg, table), set()):
                    out.append(f"{k} = {_number(v)}".ljust(40) + "# [tuned] research/walk/tune.py")
            continue
        if code == "[[synapses]]":
            syn = {}
        m = re.match(r"(\s*)(\w+)(\s*=\s*)([^#]*?)(\s*)(#.*)?$", line)
        if m and code:
            key, val = m.group(2), m.group(4)
            if table == "syn" and key in ("source", "target"):
                syn[key] = val.strip('"')
            new = None
            if table == "syn" and key == "weight":
                new = todo.get(("syn", synapse_param(syn["source"], syn["target"])))
            elif cpg and table not in (None, "syn"):
                new = todo.get((cpg[2:], table, key))
            if new is not None:
                width = len(m.group(1) + key + m.group(3) + val + (m.group(5) or ""))
                text = f"{m.group(1)}{key}{m.group(3)}{_number(new)}"
                line = text.ljust(width) + (m.group(6) or "") if m.group(6) else text
        out.append(line)
    out_path.write_text("\n".join(out) + "\n")
    print("wrote", out_path)


if __name__ == "__main__":
    main()
