"""Typed configuration: nested frozen dataclasses built from YAML, with strict keys."""

from __future__ import annotations

import dataclasses
import enum
import re
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from .config_ranges import check_order, check_value, limits_of
from .errors import InputError, MissingInputError
from .paths import looks_like_path, path_in_file
from .safe_yaml import parse_yaml, read_yaml_file

C = TypeVar("C")


class StrEnum(str, enum.Enum):
    """`enum.StrEnum` for Python 3.10."""

    def __str__(self) -> str:
        return str(self.value)


_EXPONENT_FLOAT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")


def _yaml11_float(text: str) -> float | str:
    """`1e-5` as a float: YAML 1.1 (PyYAML) wants a dot in it (`1.0e-5`)."""
    return float(text) if _EXPONENT_FLOAT.fullmatch(text.strip()) else text


def _convert(tp: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _convert(inner[0], value, where)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise InputError(f"{where}: expected a mapping, got {value!r}")
        return from_dict(tp, value, where)  # type: ignore[arg-type]
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            choices = ", ".join(str(m.value) for m in tp)
            raise InputError(f"{where}: {value!r} is not one of {choices}") from None
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise InputError(f"{where}: expected a mapping, got {value!r}")
        return dict(value)
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise InputError(f"{where}: expected a list, got {value!r}")
        (item,) = typing.get_args(tp)[:1] or (Any,)
        return tuple(_convert(item, v, f"{where}[{i}]") for i, v in enumerate(value))
    if tp is float:
        if isinstance(value, str):
            value = _yaml11_float(value)  # PyYAML reads 1e-5 (no dot) as a string
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{where}: expected a number, got {value!r}")
        try:
            return float(value)
        except OverflowError:
            raise InputError(f"{where}: {value} is too large") from None
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise InputError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, (str, int, float)):
            raise InputError(f"{where}: expected a string, got {value!r}")
        return str(value)
    return value


def from_dict(cls: type[C], data: dict[str, Any], where: str = "config") -> C:
    """Build dataclass `cls` from a mapping; unknown keys raise InputError."""
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = set(data) - set(fields)
    if unknown:
        key = sorted(unknown)[0]
        raise InputError(
            f"{where}: unknown key {key!r}; known keys: {', '.join(sorted(fields))}"
        )
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for k, v in data.items():
        default = _nested_default(fields[k])
        if default is not None and isinstance(v, dict):
            v = merge(to_dict(default), v)  # keys given apply over the field's default
        kwargs[k] = _convert(hints[k], v, f"{where}.{k}")
    for k, v in kwargs.items():
        check_value(limits_of(fields[k]), v, f"{where}.{k}")
    try:
        conf = cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{where}: {exc}") from None
    check_order(conf, where)
    return conf


def _nested_default(f: dataclasses.Field) -> Any:
    """The default instance of a nested config field, if it has one.

    A parent may give a child config other defaults than the child class has
    (`PipelineConfig.frontend` tunes the frontend for the smoother); a partial mapping
    for that field then applies over the parent's default, not the child class's.
    """
    if f.default_factory is dataclasses.MISSING:  # type: ignore[misc]
        return None
    value = f.default_factory()  # type: ignore[misc]
    return value if dataclasses.is_dataclass(value) else None


def merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    """Recursive dict merge (update wins); neither input is modified."""
    out = dict(base)
    for k, v in update.items():
        out[k] = (
            merge(out[k], v)
            if isinstance(v, dict) and isinstance(out.get(k), dict)
            else v
        )
    return out


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """`["a.b=3", "c=[1, 2]"]` -> nested dict, values parsed by YAML."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise InputError(
                f"--set {item!r}: expected KEY=VALUE, e.g. smoother.lag_s=3.0"
            )
        value = parse_yaml(raw, f"--set {item!r}")
        node = out
        *parents, leaf = key.split(".")
        if not all(parents + [leaf]):
            raise InputError(f"--set {item!r}: empty part in key {key!r}")
        for i, p in enumerate(parents):
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                done = ".".join(parents[: i + 1])
                raise InputError(
                    f"--set {item!r}: {done} was set to a value by an earlier --set;"
                    f" set either {done} or its keys, not both"
                )
        if isinstance(node.get(leaf), dict) and not isinstance(value, dict):
            raise InputError(
                f"--set {item!r}: keys of {key} were set by an earlier --set;"
                f" set either {key} or its keys, not both"
            )
        node[leaf] = value
    return out


def load_yaml(path: Path) -> dict[str, Any]:
    """A YAML mapping from `path` (empty file -> {})."""
    path = Path(path)
    if not path.is_file():
        raise MissingInputError(f"{path}: config file not found")
    data = read_yaml_file(path) or {}
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a mapping of config keys")
    return data


def to_dict(conf: Any) -> dict[str, Any]:
    """Plain-YAML mapping of a config dataclass (enums -> values, tuples -> lists)."""

    def clean(v: Any) -> Any:
        if isinstance(v, enum.Enum):
            return v.value
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v

    return clean(dataclasses.asdict(conf))


def dump_yaml(conf: Any) -> str:
    return yaml.safe_dump(to_dict(conf), sort_keys=False)


NAME_OR_PATH_KEYS = {"device"}
"""Keys that hold a preset name or a file path: taken as a path (and made relative to
the file that holds it) when the value `looks_like_path`."""


def _is_path_value(key: str, value: str, keys: set[str]) -> bool:
    return key in keys or (key in NAME_OR_PATH_KEYS and looks_like_path(value))


def absolutize(
    data: dict[str, Any],
    keys: set[str],
    base_dir: Path,
    contained_in: str | None = None,
    _prefix: str = "",
) -> dict[str, Any]:
    """Copy of `data` with relative paths under `keys` (and `NAME_OR_PATH_KEYS` values
    that are paths) made relative to `base_dir`. With `contained_in` (the file
    holding `data`, for messages) a relative path must stay inside `base_dir`: a name
    read from a file never leads outside the folder the user named (an absolute path
    is the file author's explicit choice)."""
    out: dict[str, Any] = {}
    for k, v in data.items():
        if isinstance(v, dict):
            out[k] = absolutize(v, keys, base_dir, contained_in, f"{_prefix}{k}.")
        elif (
            isinstance(v, str)
            and v
            and _is_path_value(k, v, keys)
            and not Path(v).is_absolute()
        ):
            if contained_in:
                where = f"{contained_in}: {_prefix}{k}"
                out[k] = str(path_in_file(v, base_dir, where))
            else:
                out[k] = str((base_dir / v).resolve())
        else:
            out[k] = v
    return out


Layer = Path | dict[str, Any] | tuple[str, dict[str, Any]]
"""A YAML file, a mapping, or a (name for messages, mapping) pair."""


def layered(
    cls: type[C],
    layers: typing.Sequence[Layer] = (),
    overrides: typing.Sequence[str] = (),
    path_keys: typing.Collection[str] = (),
    where: str = "config",
    set_name: str = "--set",
) -> C:
    """The one config-layering function: defaults <- each layer in order <- `--set`.

    Each layer is checked on its own first (all keys optional), so an error names the
    file or the --set that holds the bad key. Relative paths under `path_keys` are
    taken relative to the file that holds them (a --set: to the working directory).
    """
    named: list[tuple[str, dict[str, Any]]] = []
    for layer in layers:
        if isinstance(layer, Path):
            named.append(
                (
                    str(layer),
                    absolutize(
                        load_yaml(layer), set(path_keys), layer.parent, str(layer)
                    ),
                )
            )
        elif isinstance(layer, tuple):
            named.append(layer)
        else:
            named.append((where, layer))
    if overrides:
        sets = parse_overrides(list(overrides))
        named.append((set_name, absolutize(sets, set(path_keys), Path.cwd())))
    data: dict[str, Any] = {}
    for name, layer in named:
        try:
            from_dict(cls, layer, where=name)
        except InputError as exc:  # "FILE.a.b: msg" -> "FILE: a.b: msg"
            text = str(exc)
            if text.startswith(name + "."):
                text = f"{name}: {text[len(name) + 1 :]}"
            raise InputError(text) from None
        data = merge(data, layer)
    return from_dict(cls, data, where=where)
