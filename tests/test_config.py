"""The one parameter base (nms_gym._config.TomlParams): loading, packaged defaults, derived files, replace."""

from __future__ import annotations

import dataclasses

import pytest

from nms_gym._config import ConfigError, TomlParams, read_derived_toml
from nms_gym.bg import BGParams, MLRMapParams
from nms_gym.body.aid import AidParams
from nms_gym.neural import CPGParams
from nms_gym.neural.params import MLRCommand
from nms_gym.tasks.dbs import DBSParams
from nms_gym.tasks.hip_swing import HipSwingParams
from nms_gym.tasks.walk import WalkParams
from nms_gym.upper.bg import BGControllerParams

CLASSES = (BGParams, MLRMapParams, AidParams, CPGParams, MLRCommand, DBSParams, HipSwingParams, WalkParams,
           BGControllerParams)  # fmt: skip


@pytest.mark.parametrize("cls", CLASSES)
def test_every_parameter_class_loads_defaults_and_replaces_the_same_way(cls) -> None:
    assert issubclass(cls, TomlParams)
    d = cls.default()
    assert d is cls.default()  # parsed once
    assert cls.from_toml(cls.packaged_file()) == d
    field = next(f for f in dataclasses.fields(d) if f.type in ("float", float))
    changed = d.replace(**{field.name: getattr(d, field.name)})
    assert changed == d and changed is not d
    with pytest.raises(ConfigError, match=rf"{cls.__name__}: unknown field\(s\) \['not_a_field'\]"):
        d.replace(not_a_field=1.0)
    for name in ("updated",):
        assert not hasattr(cls, name)  # one method name


def test_replace_revalidates() -> None:
    with pytest.raises(ConfigError, match="dopamine"):
        BGParams.default().replace(dopamine=1.5)
    with pytest.raises(ConfigError, match="w_energy"):
        DBSParams.default().replace(w_energy=-1.0)


def test_a_version_file_states_only_what_differs(tmp_path) -> None:
    v0, v1 = HipSwingParams.packaged("hip_swing"), HipSwingParams.packaged("hip_swing_v1")
    differ = {f.name for f in dataclasses.fields(v0) if getattr(v0, f.name) != getattr(v1, f.name)}
    assert differ == {"network"}
    text = HipSwingParams.packaged_file("hip_swing_v1.toml").read_text()
    keys = [ln.split("=")[0].strip() for ln in text.splitlines() if ln and not ln.startswith("#")]
    assert keys == ["base", "network"]
    # the derivation: tables merge key by key, chains are followed, cycles and bad names are errors
    (tmp_path / "a.toml").write_text('x = 1\ny = 2\n[t]\np = 1\nq = 2\n')
    (tmp_path / "b.toml").write_text('base = "a.toml"\ny = 3\n[t]\nq = 4\n')
    (tmp_path / "c.toml").write_text('base = "b.toml"\nz = 5\n')
    assert read_derived_toml(tmp_path / "c.toml") == {"x": 1, "y": 3, "z": 5, "t": {"p": 1, "q": 4}}
    (tmp_path / "a.toml").write_text('base = "c.toml"\n')
    with pytest.raises(ConfigError, match="cycle"):
        read_derived_toml(tmp_path / "c.toml")
    (tmp_path / "d.toml").write_text('base = "../a.toml"\n')
    with pytest.raises(ConfigError, match="sibling"):
        read_derived_toml(tmp_path / "d.toml")
    (tmp_path / "e.toml").write_text('base = "missing.toml"\n')
    with pytest.raises(ConfigError, match="no such file"):
        read_derived_toml(tmp_path / "e.toml")
