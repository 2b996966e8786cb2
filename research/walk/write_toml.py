"""Write a tuned parameter set (the JSON of a tune.py "x = {...}" line) into nms_gym/loop/walk.toml, keeping its
comments and tags: values are replaced in place (both legs), missing keys are inserted after the table header.
Run: .venv/bin/python research/walk/write_toml.py x.json"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from tune import PARAMS

PATH = Path(__file__).resolve().parents[2] / "nms_gym" / "loop" / "walk.toml"


def main() -> None:
    x = json.loads(Path(sys.argv[1]).read_text())
    lines = PATH.read_text().splitlines()
    cpg, table, syn = None, None, {}
    out: list[str] = []
    todo = {}
    for name, path, _, _ in PARAMS:
        if name in x:
            if path == ("cmd", "sigma_s"):
                for joint in ("hip", "knee", "ankle"):
                    todo[(joint, "params", "sigma_s")] = x[name]
            else:
                todo[path] = x[name]
    present = _present(lines)
    for line in lines:
        code = line.split("#", 1)[0].strip()
        if code == "[[cpgs]]":
            cpg, table = None, None
        elif code.startswith("[cpgs."):
            table = code[6:-1]
            out.append(line)
            joint = (cpg or "")[2:]
            for (j, t, k), v in ((p, v) for p, v in todo.items() if len(p) == 3):
                if j == joint and t == table and k not in present.get((cpg, table), set()):
                    out.append(f"{k} = {v:.4g}".ljust(40) + "# [tuned] research/walk/tune.py")
            continue
        elif code == "[[synapses]]":
            table, syn = "syn", {}
        m = re.match(r"(\s*)(\w+)(\s*=\s*)([^#]*?)(\s*)(#.*)?$", line)
        if m and code:
            key, val = m.group(2), m.group(4)
            if key == "name":
                cpg = val.strip('"')
            if table == "syn" and key in ("source", "target"):
                syn[key] = val.strip('"')
            new = None
            if table == "syn" and key == "weight":
                s, t = syn["source"], syn["target"]
                if s.endswith("hip.F") and t.endswith("hip.F"):
                    new = todo.get(("syn", "lr"))
                elif s.endswith("hip.E") and t.endswith("knee.F"):
                    new = todo.get(("syn", "hipE_kneeF"))
                else:
                    new = todo.get(("syn", t.split(".")[0][2:]))
            elif cpg and table not in (None, "syn"):
                new = todo.get((cpg[2:], table, key))
            if new is not None:
                width = len(m.group(1) + key + m.group(3) + val + (m.group(5) or ""))
                text = f"{m.group(1)}{key}{m.group(3)}{new:.4g}"
                line = text.ljust(width) + (m.group(6) or "") if m.group(6) else text
        out.append(line)
    PATH.write_text("\n".join(out) + "\n")
    print("wrote", PATH)


def _present(lines: list[str]) -> dict[tuple[str, str], set[str]]:
    """The keys each (CPG name, sub-table) has."""
    cpg, table, out = None, None, {}
    for line in lines:
        code = line.split("#", 1)[0].strip()
        if code == "[[cpgs]]":
            cpg, table = None, None
        elif code.startswith("[cpgs."):
            table = code[6:-1]
        elif code.startswith("["):
            cpg, table = None, None
        elif "=" in code:
            key, val = (v.strip() for v in code.split("=", 1))
            if key == "name" and table is None:
                cpg = val.strip('"')
            elif cpg and table:
                out.setdefault((cpg, table), set()).add(key)
    return out


if __name__ == "__main__":
    main()
