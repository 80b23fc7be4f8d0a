"""Typed results <-> JSON: the numbers a stage writes (metrics.json, comparison.json)
are frozen dataclasses, and their JSON is built from the fields, in field order.

`to_json(record)` writes a dataclass as a mapping (enums as their values, tuples as
lists); a field made with `optional()` is left out while it is None (a key that
today's files hold only sometimes, such as `undefined_reason`), and a field made
with `inline()` writes its record's keys into the parent's mapping (a flat JSON
block built from two records). `from_json(cls, data)` reads such a mapping back,
strictly: an unknown or missing key raises, so `to_json(from_json(cls, d)) == d`
holds exactly for every file the writer made. `json_text` writes non-finite numbers
as null: a `float` field (not `float | None`) reads null back as NaN.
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
_INLINE = "inline"


def optional() -> Any:
    """A field that defaults to None and is left out of the JSON while None."""
    return dataclasses.field(default=None, metadata={_OMIT_NONE: True})


def inline(optional: bool = False) -> Any:
    """A record field whose keys go into the parent's mapping (`optional`: it
    defaults to None, and then no keys)."""
    if optional:
        return dataclasses.field(
            default=None, metadata={_OMIT_NONE: True, _INLINE: True}
        )
    return dataclasses.field(metadata={_INLINE: True})


def to_json(value: Any) -> Any:
    """A record (or a value inside one) as JSON-ready Python objects."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out = {}
        for f in dataclasses.fields(value):
            v = getattr(value, f.name)
            if v is None and f.metadata.get(_OMIT_NONE):
                continue
            if f.metadata.get(_INLINE):
                out.update(to_json(v))
            else:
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
        hints = _hints(tp)
        values: dict[str, Any] = {}
        own = dict(data)
        for name, f in fields.items():
            if f.metadata.get(_INLINE):
                kinds = list(typing.get_args(hints[name])) or [hints[name]]
                kind = next(a for a in kinds if a is not type(None))
                keys = {g.name for g in dataclasses.fields(kind)}
                part = {k: own.pop(k) for k in list(own) if k in keys}
                if part or f.default is dataclasses.MISSING:
                    values[name] = _read(kind, part, where)
        unknown = sorted(set(own) - set(fields))
        if unknown:
            raise ValueError(f"{where}: unknown keys {unknown}")
        for name, f in fields.items():
            if f.metadata.get(_INLINE):
                continue
            if name in own:
                values[name] = _read(hints[name], own[name], f"{where}.{name}")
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
    if tp is float and data is None:  # json_text wrote a non-finite number
        return float("nan")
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
