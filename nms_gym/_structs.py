"""Named structures of arrays for the compiled kernels: one pointer across the Python → numba boundary.

A :class:`KernelStruct` is a numba ``StructRef`` (a reference-counted struct of named fields) that also keeps its
fields as ordinary Python attributes, so that Python code reads ``state.y`` directly while compiled code receives the
whole structure as one argument and reads ``st.y``. Both see the same arrays (a kernel's writes are visible in
Python at once); fields are never rebound — build a new structure with :meth:`KernelStruct._replace` instead.

Why not a ``NamedTuple``: numba types a NamedTuple argument member by member on every call (about 0.13 µs per
member), so the dozens of arrays a control step passes would cost several µs; a StructRef costs one pointer (about
0.6 µs per call, whatever its size). Inside the kernels a field access is a load (the kernels read the fields they
use in their loops into locals once).

Declaring one (at module level, so that its numba type pickles by reference and the kernels that take it cache)::

    LoopState = struct_class("LoopState", ("y", "t", ...), __name__)

which defines and registers the numba type class ``LoopStateType`` in that module too.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any, ClassVar

import numba as nb
from numba.core import types
from numba.experimental import structref

__all__ = ["KernelStruct", "StructType", "declare_struct", "kernel_for", "struct_class"]


class StructType(types.StructRef):
    """Base of the numba types of the kernel structures (fields typed by their values, literals dropped)."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


def _rebuild(cls: type, values: tuple) -> KernelStruct:
    return cls(*values)


class KernelStruct(structref.StructRefProxy):
    """Base of the kernel structures (see the module docstring). Subclasses set ``_fields`` and are declared with
    :func:`declare_struct`; they are built with the fields positionally or by name, all required."""

    _fields: ClassVar[tuple[str, ...]] = ()
    _make: ClassVar[Callable[..., Any]]
    numba_type_class: ClassVar[type[StructType]]  # the registered numba type class (set by declare_struct)

    def __new__(cls, *args: Any, **kwargs: Any) -> KernelStruct:
        fields = cls._fields
        if len(args) > len(fields):
            raise TypeError(f"{cls.__name__}: expected at most {len(fields)} fields, got {len(args)}")
        values = dict(zip(fields, args, strict=False))
        for k, v in kwargs.items():
            if k not in fields:
                raise TypeError(f"{cls.__name__}: unknown field {k!r}; the fields are {list(fields)}")
            if k in values:
                raise TypeError(f"{cls.__name__}: field {k!r} given twice")
            values[k] = v
        missing = [f for f in fields if f not in values]
        if missing:
            raise TypeError(f"{cls.__name__}: missing field(s) {missing}")
        ordered = tuple(values[f] for f in fields)
        self = cls._make(*ordered)
        self.__dict__.update(zip(fields, ordered, strict=True))
        return self

    def __iter__(self) -> Iterator[Any]:
        return (self.__dict__[f] for f in self._fields)

    def __len__(self) -> int:
        return len(self._fields)

    def __reduce__(self) -> tuple:
        return _rebuild, (type(self), tuple(self))

    def _replace(self, **changes: Any) -> KernelStruct:
        """A new structure with some fields replaced (the others are the same objects)."""
        return type(self)(**{f: changes.get(f, self.__dict__[f]) for f in self._fields})

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(self._fields)})"


def declare_struct(type_class: type[StructType]) -> Callable[[type[KernelStruct]], type[KernelStruct]]:
    """Class decorator binding a :class:`KernelStruct` subclass to its registered numba type class: defines the
    compiled constructor, the boxing, and a cached factory (``cls._make``)."""

    def bind(cls: type[KernelStruct]) -> type[KernelStruct]:
        if not cls._fields:
            raise TypeError(f"{cls.__name__}: no _fields")
        structref.define_constructor(cls, type_class, cls._fields)
        structref.define_boxing(type_class, cls)

        @nb.njit(cache=True)
        def make(*values):
            return cls(*values)

        cls._make = make
        cls.numba_type_class = type_class
        return cls

    return bind


def struct_class(name: str, fields: Sequence[str], module: str, doc: str | None = None) -> type[KernelStruct]:
    """A :class:`KernelStruct` class ``name`` with ``fields``, declared in ``module`` (pass ``__name__``): its numba
    type class ``<name>Type`` is registered and set in that module, so that both pickle by reference."""
    mod = sys.modules[module]
    type_class = structref.register(type(f"{name}Type", (StructType,), {"__module__": module}))
    setattr(mod, type_class.__name__, type_class)
    doc = doc or f"Kernel structure of the fields {', '.join(fields)}."
    cls = type(name, (KernelStruct,), {"__module__": module, "__qualname__": name, "_fields": tuple(fields),
                                       "__doc__": doc})  # fmt: skip
    return declare_struct(type_class)(cls)


_CLONES: dict[tuple[int, tuple[type, ...]], Any] = {}


def kernel_for(dispatcher: Any, *types_: type) -> Any:
    """``dispatcher`` itself when every class in ``types_`` belongs to nms_gym, else an uncached copy of it.

    A compiled kernel specialises on the classes of its structure arguments (a body handle, a task's kernel state),
    and numba's cache index pickles every specialisation's signature: one for a class defined outside the package
    (a user's task or body model) would make every later process that loads the package's cache fail to unpickle
    the index unless it imports that module. Such classes get their own, uncached copy of the kernel instead
    (compiled once per process), keeping the package's cache to the package's own types.
    """
    if all(t.__module__ == "nms_gym" or t.__module__.startswith("nms_gym.") for t in types_):
        return dispatcher
    key = (id(dispatcher), types_)
    clone = _CLONES.get(key)
    if clone is None:
        options = {k: v for k, v in dispatcher.targetoptions.items() if k in ("error_model", "fastmath", "boundscheck")}
        clone = _CLONES[key] = nb.njit(**options)(dispatcher.py_func)
    return clone
