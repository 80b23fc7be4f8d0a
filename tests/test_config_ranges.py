"""Every numeric config field declares its range, and values outside it are refused."""

from __future__ import annotations

import ast
import dataclasses
import math
import typing
from pathlib import Path

import pytest

from backend.baselines.sfm import SfmConfig
from backend.config import PipelineConfig
from backend.evaluation.consistency import ConsistencyRunConfig
from backend.evaluation.motion_characterize import MotionCharacterizeConfig
from backend.experiments.spec import ExperimentFile
from backend.viewer import ViewConfig
from backend.vio.assembly import WindowConfig
from frontend.config import from_dict
from frontend.config_ranges import limits_of
from frontend.datasets.bag_import import BagImportConfig
from frontend.datasets.imu_log import LogConfig
from frontend.errors import InputError
from frontend.imu_noise.characterize import CharacterizeConfig
from frontend.selfcal import SelfCalConfig
from frontend.sim import SimulatorConfig

ROOTS = (
    PipelineConfig,
    SimulatorConfig,
    ExperimentFile,
    SfmConfig,
    CharacterizeConfig,
    ConsistencyRunConfig,
    MotionCharacterizeConfig,
    LogConfig,
    BagImportConfig,
    ViewConfig,
    WindowConfig,
    SelfCalConfig,
)
"""Every config class, through the classes nested in these."""

REPO = Path(__file__).resolve().parents[1]


def _members(tp: object) -> set[object]:
    """`tp` and the types inside it (`X | None`, `tuple[X, ...]`, nested)."""
    out = {tp}
    for a in typing.get_args(tp):
        out |= _members(a)
    return out


def config_classes() -> dict[str, type]:
    """Name -> class of every dataclass reachable from `ROOTS`."""
    found: dict[str, type] = {}

    def walk(cls: type) -> None:
        if found.get(cls.__name__) is cls:
            return
        assert cls.__name__ not in found, f"two config classes {cls.__name__}"
        found[cls.__name__] = cls
        for tp in typing.get_type_hints(cls).values():
            for a in _members(tp):
                if isinstance(a, type) and dataclasses.is_dataclass(a):
                    walk(a)

    for root in ROOTS:
        walk(root)
    return found


CLASSES = config_classes()


def _is_numeric(tp: object) -> bool:
    return any(a in (int, float) for a in _members(tp))


def numeric_fields() -> list[tuple[str, dataclasses.Field]]:
    """(Class.field, field) of every int/float (optional, or a tuple of them) field."""
    out = []
    for name, cls in CLASSES.items():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if _is_numeric(hints[f.name]):
                out.append((f"{name}.{f.name}", f))
    return out


FIELDS = numeric_fields()


def _default(f: dataclasses.Field) -> object:
    return f.default_factory() if callable(f.default_factory) else f.default


def _source_config_names() -> set[str]:
    """Dataclasses named `*Config` in frontend/ and backend/, and every class the
    code builds with `from_dict` or `layered`."""
    names = set()
    for path in [*REPO.glob("frontend/**/*.py"), *REPO.glob("backend/**/*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef) and node.name.endswith("Config"):
                if any("dataclass" in ast.unparse(d) for d in node.decorator_list):
                    names.add(node.name)
            elif (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name)
                and node.func.id in ("from_dict", "layered")
                and node.args
                and isinstance(node.args[0], ast.Name)
                and node.args[0].id[0].isupper()
            ):
                names.add(node.args[0].id)
    return names


def test_every_config_class_is_walked():
    """A new config class (or a class built from a mapping) not reachable from ROOTS
    fails here: nest it in a config, or add it to ROOTS."""
    missing = sorted(_source_config_names() - set(CLASSES))
    assert not missing, missing
    assert {"ExperimentFile", "SimulateEntry", "TimingConfig"} <= set(CLASSES)


def test_every_numeric_field_has_a_range():
    """A new numeric field without a range fails here: declare it with
    `ranged(default, range)` (frontend/config_ranges.py)."""
    missing = sorted(key for key, f in FIELDS if limits_of(f) is None)
    assert not missing, missing
    assert len(FIELDS) > 190


@pytest.mark.parametrize("key,f", FIELDS, ids=[k for k, _ in FIELDS])
def test_defaults_in_range(key, f):
    limits = limits_of(f)
    assert limits is not None, key
    default = _default(f)
    values = default if isinstance(default, tuple) else (default,)
    for v in values:
        assert v is None or limits.range.holds(v), (key, v)
    if isinstance(default, tuple):
        assert limits.lengths is None or len(default) in limits.lengths, key
        assert not limits.increasing or list(default) == sorted(default), key
    if limits.at_least is not None:
        cls = CLASSES[key.split(".")[0]]
        other = {g.name: g for g in dataclasses.fields(cls)}[limits.at_least]
        assert _default(other) <= default, key


@pytest.mark.parametrize(
    "data,match",
    [
        ({"smoother": {"lag_s": -1.0}}, "lag_s: -1 is out of range"),
        ({"smoother": {"lag_s": math.nan}}, "lag_s: nan is not a finite"),
        ({"smoother": {"lag_s": 10**400}}, "too large"),
        ({"frontend": {"detector": {"block_size": 0}}}, "block_size"),
        ({"start_s": math.inf}, "start_s: inf is not a finite"),
        ({"vision": {"min_depth_m": 5.0, "max_depth_m": 1.0}}, "exceeds max_depth_m"),
    ],
)
def test_out_of_range_refused(data, match):
    with pytest.raises(InputError, match=match):
        from_dict(PipelineConfig, data)


def test_in_range_accepted():
    conf = from_dict(PipelineConfig, {"smoother": {"lag_s": 2}, "start_s": 0})
    assert conf.smoother.lag_s == 2.0


def test_exponent_without_a_dot_is_a_number():
    """PyYAML (YAML 1.1) reads `5e-5` as a string; a float field takes it as the
    number, from a file or from --set, and a word still gets the one-line error."""
    from backend.config import load_pipeline_config

    conf = load_pipeline_config(overrides=["smoother.td_random_walk_s=5e-5"])
    assert conf.smoother.td_random_walk_s == 5e-5
    conf = from_dict(PipelineConfig, {"smoother": {"lag_s": "3E0"}})
    assert conf.smoother.lag_s == 3.0
    with pytest.raises(InputError, match="lag_s: expected a number, got 'fast'"):
        from_dict(PipelineConfig, {"smoother": {"lag_s": "fast"}})
