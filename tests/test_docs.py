"""The env docstrings' tables against the machine-readable specs they document (so that neither drifts)."""

from __future__ import annotations

import re

import numpy as np
import pytest

import nms_gym
from nms_gym.envs import DBSEnv, HipSwingEnv, HipSwingV1Env
from nms_gym.neural.command import COMMAND
from nms_gym.tasks import dbs, hip_swing, markdown_info_table, markdown_observation_table
from nms_gym.tasks.hip_swing import HipSwingParams

SECTIONS = ("Description", "Action Space", "Observation Space", "Rewards", "Starting State", "Episode End",
            "Arguments", "Version History")  # fmt: skip


def _section(doc: str, name: str) -> str:
    m = re.search(rf"## {name}\n(.*?)(?=\n    ## |\Z)", doc, re.S)
    assert m, f"docstring section '## {name}' missing"
    return m.group(1)


def _rows(text: str) -> list[list[str]]:
    rows = []
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("|") and not line.startswith("|---") and not line.startswith("| index"):
            rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def _number(text: str) -> float:
    return np.pi if text == "π" else float(text)


ENVS = [HipSwingV1Env, HipSwingEnv]
TASK_FILES = {HipSwingV1Env: "hip_swing_v1", HipSwingEnv: "hip_swing"}


@pytest.mark.parametrize("cls", [*ENVS, DBSEnv])
def test_the_docstring_has_every_gymnasium_section(cls):
    for name in SECTIONS:
        _section(cls.__doc__, name)
    assert "<<" not in cls.__doc__  # every template field filled
    task_file = TASK_FILES.get(cls, "dbs")
    assert f"nms_gym/tasks/{task_file}.toml" in _section(cls.__doc__, "Rewards")


def test_dbs_action_table_equals_the_stimulator_fields():
    from nms_gym.upper import BGController

    fields = BGController(1, 0.02, 0.1, inputs="dbs").action_fields
    rows = _rows(_section(DBSEnv.__doc__, "Action Space"))
    assert [(float(lo), float(hi)) for *_, lo, hi in rows] == [(f.low, f.high) for f in fields]
    assert [r[2] for r in rows] == [f.unit for f in fields]


def test_version_histories_name_both_versions():
    v1 = _section(HipSwingV1Env.__doc__, "Version History")
    assert "* v1" in v1 and "* v0" in v1
    assert "HipSwing-v1" in _section(HipSwingEnv.__doc__, "Version History")


@pytest.mark.parametrize("cls", ENVS)
def test_action_table_equals_the_command_table(cls):
    rows = _rows(_section(cls.__doc__, "Action Space"))
    assert len(rows) == len(COMMAND)
    for row, field in zip(rows, COMMAND, strict=True):
        _, name, unit, low, high = row
        assert field.symbol in name or field.name in name, (row, field.name)
        assert unit.split(" ")[0] == field.unit.split(" ")[0], (row, field.unit)
        assert (_number(low), _number(high)) == (field.low, field.high), (row, field.name)


@pytest.mark.parametrize(("cls", "task"), [(c, hip_swing) for c in ENVS] + [(DBSEnv, dbs)])
def test_observation_and_info_tables_are_generated_from_the_task(cls, task):
    """The docstring's tables are the task's tables (one source): every row of each, in order, and the space's
    length; the info keys the engine reports are exactly the documented ones."""
    doc = " ".join(cls.__doc__.split())
    section = _section(cls.__doc__, "Observation Space")
    assert f"({len(task.OBSERVATIONS)},)" in section.replace(" ", "")
    for table in (markdown_observation_table(task.OBSERVATIONS), markdown_info_table(task.OBSERVATIONS, task.INFOS)):
        assert " ".join(table.split()) in doc
    keys = [o.info for o in task.OBSERVATIONS if o.info] + [e.name for e in task.INFOS]
    env = cls()
    _, info = env.reset(seed=0)
    upper = env.engine.upper
    engine_keys = {"time", "command", "effective_command"} | set(upper.info() if upper else ())
    assert [k for k in info if k not in engine_keys] == keys
    env.close()


@pytest.mark.parametrize("cls", ENVS)
def test_documented_defaults_equal_the_task_file(cls):
    start = " ".join(_section(cls.__doc__, "Starting State").split())
    p = HipSwingParams.packaged(TASK_FILES[cls])

    def interval(after: str) -> tuple[float, float]:
        m = re.search(re.escape(after) + r"\s*\[([-\d.]+), ([-\d.]+)\]", start)
        assert m, after
        return float(m.group(1)), float(m.group(2))

    assert interval("P* ∈") == p.period_range
    assert interval("A* ∈") == p.amplitude_range
    assert interval("once at a time in") == p.change_time_range
    assert float(re.search(r"probability ([\d.]+)", start).group(1)) == p.change_probability
    end = _section(cls.__doc__, "Episode End")
    assert f"{nms_gym.EPISODE_STEPS} steps" in end
