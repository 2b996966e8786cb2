"""Typed, strict loading of TOML data into frozen dataclasses.

Every data file of the package (body parameters, CPG parameters, loop couplings, task weights,
impairment profiles, agent configs) goes through :func:`from_mapping`, so all of them share one set of
rules:

* an unknown key is an error that names the key and lists the valid ones;
* a missing key (a field without a default) is an error that names it;
* values are type-checked against the dataclass annotations (``float`` accepts ``int``, ``bool`` does
  not accept numbers, tuples are checked element by element, nested dataclasses recurse);
* nothing is evaluated: the files are plain data.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A data file or mapping does not match the dataclass it is parsed into."""


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(value: Any, tp: Any, where: str) -> Any:
    """Check ``value`` against the annotation ``tp`` and return it in canonical form."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(value, arg, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(f"{where}: expected {_type_name(tp)}, got {value!r}")
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{where}: expected one of {list(args)}, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a table for {tp.__name__}, got {value!r}")
        return from_mapping(tp, value, where=where)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected an array, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected an array of length {len(args)}, got {len(value)}")
        return tuple(_convert(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True)))
    if origin in (dict, Mapping) or tp is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: expected a table, got {value!r}")
        vt = args[1] if len(args) == 2 else Any
        return {str(k): _convert(v, vt, f"{where}.{k}") for k, v in value.items()}
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    raise TypeError(f"{where}: unsupported annotation {tp!r}")  # a programming error, not bad input


def from_mapping(cls: type[T], data: Mapping[str, Any], *, where: str | None = None) -> T:
    """Build the (frozen) dataclass ``cls`` from ``data``, strictly.

    Args:
        cls: the dataclass type.
        data: a mapping, usually a parsed TOML table.
        where: a label for error messages (file name and table path).

    Raises:
        ConfigError: on unknown keys, missing keys or values of the wrong type; the message names the key.
    """
    where = where or cls.__name__
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a table, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; valid keys are {sorted(fields)}")
    kwargs = {}
    for name, field in fields.items():
        if name in data:
            kwargs[name] = _convert(data[name], hints[name], f"{where}.{name}")
        elif field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{where}: missing key '{name}'")
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:
        # the dataclass's own check does not know where it was read from: say it (file and table path)
        raise ConfigError(f"{where}: {exc}") from exc


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file. Every failure is a :class:`ConfigError` naming the file: missing, a directory, unreadable,
    not UTF-8 text, or invalid TOML."""
    if not isinstance(path, str | Path) or str(path) == "":
        raise ConfigError(f"expected the path of a TOML file, got {path!r}")
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: no such file")
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory, expected a TOML file")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a UTF-8 text file (a TOML file was expected): {exc.reason}") from exc
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read: {exc.strerror or exc}") from exc


def apply_overrides(data: dict[str, Any], overrides: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """Apply command-line ``key=value`` overrides (``--set``) to parsed TOML ``data`` in place and return it: dotted
    keys name nested tables (created if missing), values are parsed as TOML literals, else kept as strings. The
    caller validates the result (``from_mapping``), so an unknown key is reported there."""
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected key=value")
        key, raw = item.split("=", 1)
        key = key.strip()
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        node = data
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {key}: '{part}' is not a table")
        node[parts[-1]] = value
    return data


def override(obj: T, updates: Mapping[str, Any], *, where: str | None = None) -> T:
    """Return a copy of the dataclass ``obj`` with dotted-key ``updates`` applied and re-validated.

    ``override(cfg, {"ppo.learning_rate": 1e-4, "total_timesteps": 4096})``. Unknown keys are errors.
    """
    where = where or type(obj).__name__
    data = to_dict(obj)
    for dotted, value in updates.items():
        node = data
        parts = dotted.split(".")
        for part in parts[:-1]:
            if not isinstance(node, dict) or part not in node:
                raise ConfigError(f"{where}: unknown key '{dotted}'")
            node = node[part]
        if not isinstance(node, dict) or parts[-1] not in node:
            raise ConfigError(f"{where}: unknown key '{dotted}'")
        node[parts[-1]] = value
    return from_mapping(type(obj), data, where=where)


def to_dict(obj: Any) -> Any:
    """Dataclass → plain dict/list tree (TOML/JSON friendly; tuples become lists)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init}
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj


BASE_KEY = "base"
"""The key by which a TOML file derives from a sibling file: ``base = "hip_swing.toml"`` takes every value of that
file (recursively) and the file states only what differs."""


def read_derived_toml(path: str | Path) -> dict[str, Any]:
    """:func:`read_toml` with derivation: a top-level ``base = "<sibling file>"`` is replaced by that file's values,
    which this file's own keys override (tables merged key by key; a chain of bases is followed; a cycle is an
    error naming the files)."""
    chain: list[Path] = []
    data: dict[str, Any] = {}
    p = Path(path)
    layers = []
    while True:
        if p.resolve() in chain:
            raise ConfigError(f"{p.name}: '{BASE_KEY}' derives in a cycle: {' -> '.join(c.name for c in chain)}")
        chain.append(p.resolve())
        layer = read_toml(p)
        base = layer.pop(BASE_KEY, None)
        layers.append(layer)
        if base is None:
            break
        if not isinstance(base, str) or Path(base).name != base or not base.endswith(".toml"):
            raise ConfigError(f"{p.name}: '{BASE_KEY}' must name a sibling .toml file, got {base!r}")
        p = p.parent / base
    for layer in reversed(layers):
        data = _merge(data, layer)
    return data


def _merge(base: dict[str, Any], top: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in top.items():
        out[k] = _merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), dict) else v
    return out


class TomlParams:
    """The base of every TOML-backed parameter dataclass: one way to load, default and change them.

    A subclass (a frozen dataclass) names its packaged file in ``_toml = ("package", "file.toml")`` and, when its
    values are one table of that file, the table in ``_table``. Then:

    * ``from_toml(path, table=None)`` parses a file strictly (unknown keys are errors naming the key; a ``base``
      key derives the file from a sibling, :func:`read_derived_toml`);
    * ``default()`` is the packaged file's (the dataclass defaults without one), ``from_package(name)`` another
      packaged file's (each parsed once);
    * ``replace(**changes)`` is a validated copy with fields changed (dotted keys reach nested tables; an unknown
      field is an error naming it; the dataclass's own checks run again).
    """

    _toml: typing.ClassVar[tuple[str, str]]
    _table: typing.ClassVar[str | None] = None

    @classmethod
    def from_toml(cls: type[T], path: str | Path, table: str | None = None) -> T:
        """Load ``path`` (its ``table``, default the class's) strictly into the class."""
        data = read_derived_toml(path)
        table = table if table is not None else cls._table  # type: ignore[attr-defined]
        where = Path(path).name
        if table is not None:
            if table not in data:
                raise ConfigError(f"{where}: missing table [{table}]")
            data, where = data[table], f"{where}[{table}]"
        return from_mapping(cls, data, where=where)

    @classmethod
    def default(cls: type[T]) -> T:
        """The packaged defaults (``_toml``), parsed once; a class without a packaged file: its dataclass defaults."""
        if not hasattr(cls, "_toml"):
            try:
                return cls()
            except TypeError as exc:
                raise ConfigError(f"{cls.__name__}: no packaged file (_toml) and not every field has a default "
                                  f"({exc})") from None  # fmt: skip
        return cls.from_package()  # type: ignore[attr-defined]

    @classmethod
    def from_package(cls: type[T], name: str | None = None) -> T:
        """A packaged file of the class's package (default: its own ``_toml`` file), parsed once."""
        key = (cls, cls._toml[1] if name is None else name)  # type: ignore[attr-defined]
        if key not in _PACKAGED:
            _PACKAGED[key] = cls.from_toml(cls.packaged_file(name))  # type: ignore[attr-defined]
        return _PACKAGED[key]

    @classmethod
    def packaged_file(cls, name: str | None = None) -> Path:
        """The path of a packaged file of the class's package (default: its own ``_toml`` file)."""
        from importlib import resources

        package, file = cls._toml
        return Path(str(resources.files(package) / (file if name is None else name)))

    def replace(self: T, **changes: Any) -> T:
        """A validated copy with some fields changed (``dotted.keys`` for nested tables); an unknown field is a
        :class:`ConfigError` naming it and the valid ones."""
        owner = type(self).__name__
        names = {f.name for f in dataclasses.fields(self)}  # type: ignore[arg-type]
        unknown = sorted(k for k in changes if k.split(".", 1)[0] not in names)
        if unknown:
            raise ConfigError(f"{owner}: unknown field(s) {unknown}; valid fields are {sorted(names)}")
        return override(self, changes, where=owner)


_PACKAGED: dict[tuple[type, str], Any] = {}
