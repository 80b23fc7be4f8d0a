"""Typed results <-> JSON: the numbers a stage writes (metrics.json, comparison.json)
are frozen dataclasses, and their JSON is built from the fields, in field order.

`to_json(record)` writes a dataclass as a mapping (enums as their values, tuples as
lists); a field made with `optional()` is left out while it is None (a key that
today's files hold only sometimes, such as `undefined_reason`). `from_json(cls,
data)` reads such a mapping back, strictly: an unknown or missing key raises, so
`to_json(from_json(cls, d)) == d` holds exactly for every file the writer made.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import sys
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

T = TypeVar("T")

_OMIT_NONE = "omit_none"


def optional() -> Any:
    """A field that defaults to None and is left out of the JSON while None."""
    return dataclasses.field(default=None, metadata={_OMIT_NONE: True})


def to_json(value: Any) -> Any:
    """A record (or a value inside one) as JSON-ready Python objects."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out = {}
        for f in dataclasses.fields(value):
            v = getattr(value, f.name)
            if v is None and f.metadata.get(_OMIT_NONE):
                continue
            out[f.name] = to_json(v)
        return out
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, (list, tuple)):
        return [to_json(v) for v in value]
    if isinstance(value, Mapping):
        return {k: to_json(v) for k, v in value.items()}
    return value


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls, vars(sys.modules[cls.__module__]))


def from_json(cls: type[T], data: Any, where: str = "") -> T:
    """The record `cls` from its JSON mapping; ValueError names a key that does not
    fit (unknown, missing, wrong kind)."""
    return typing.cast(T, _read(cls, data, where or cls.__name__))


def _read(tp: Any, data: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if data is None and type(None) in args:
            return None
        kinds = [a for a in args if a is not type(None)]
        if len(kinds) == 1:
            return _read(kinds[0], data, where)
        for kind in kinds:  # primitives only: a record field has one record type
            if _is_kind(kind, data):
                return _read(kind, data, where)
        raise ValueError(f"{where}: {data!r} is none of {tp}")
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(data, Mapping):
            raise ValueError(f"{where}: expected a mapping, got {data!r}")
        fields = {f.name: f for f in dataclasses.fields(tp)}
        unknown = sorted(set(data) - set(fields))
        if unknown:
            raise ValueError(f"{where}: unknown keys {unknown}")
        hints = _hints(tp)
        values = {}
        for name, f in fields.items():
            if name in data:
                values[name] = _read(hints[name], data[name], f"{where}.{name}")
            elif f.default is dataclasses.MISSING:
                raise ValueError(f"{where}: missing key {name!r}")
        return tp(**values)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return tp(data)
    if origin is dict:
        if not isinstance(data, Mapping):
            raise ValueError(f"{where}: expected a mapping, got {data!r}")
        return {k: _read(args[1], v, f"{where}.{k}") for k, v in data.items()}
    if origin in (list, tuple):
        if not isinstance(data, list):
            raise ValueError(f"{where}: expected a list, got {data!r}")
        item = args[0]
        items = [_read(item, v, f"{where}[{i}]") for i, v in enumerate(data)]
        return items if origin is list else tuple(items)
    if not _is_kind(tp, data):
        raise ValueError(f"{where}: expected {tp}, got {data!r}")
    return data


def _is_kind(tp: Any, data: Any) -> bool:
    if tp is float:  # JSON writes 2.0 and 2 alike for a float that is whole
        return isinstance(data, (int, float)) and not isinstance(data, bool)
    if tp is int:
        return isinstance(data, int) and not isinstance(data, bool)
    origin = typing.get_origin(tp) or tp
    if origin in (list, tuple):
        return isinstance(data, list)
    if origin is dict or dataclasses.is_dataclass(tp):
        return isinstance(data, Mapping)
    return isinstance(data, origin)
