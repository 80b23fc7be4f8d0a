"""Every numeric config field has a range, and values outside it are refused."""

from __future__ import annotations

import dataclasses
import math
import typing

import pytest

from backend.baselines.sfm import SfmConfig
from backend.config import PipelineConfig
from frontend.config import from_dict
from frontend.config_ranges import RANGES
from frontend.datasets.imu_log import LogConfig
from frontend.errors import InputError
from frontend.imu_noise.characterize import CharacterizeConfig
from frontend.sim import SimulatorConfig

ROOTS = (PipelineConfig, SfmConfig, SimulatorConfig, CharacterizeConfig, LogConfig)


def numeric_fields(cls) -> list[tuple[str, object]]:
    """(Class.field, default) of every int/float (or tuple of them) field, nested."""
    out = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        args = set(typing.get_args(tp)) | {tp}
        if any(dataclasses.is_dataclass(a) for a in args):
            sub = next(a for a in args if dataclasses.is_dataclass(a))
            out += numeric_fields(sub)
        elif args & {int, float} or any(
            typing.get_origin(a) is tuple and set(typing.get_args(a)) & {int, float}
            for a in args
        ):
            default = f.default_factory() if callable(f.default_factory) else f.default
            out.append((f"{cls.__name__}.{f.name}", default))
    return out


FIELDS = [x for root in ROOTS for x in numeric_fields(root)]


def test_every_numeric_field_has_a_range():
    """A new numeric field without a range fails here (add it to RANGES)."""
    missing = sorted({k for k, _ in FIELDS} - set(RANGES))
    assert not missing, missing
    assert len(FIELDS) > 100


@pytest.mark.parametrize("key,default", FIELDS, ids=[k for k, _ in FIELDS])
def test_defaults_in_range(key, default):
    values = default if isinstance(default, tuple) else (default,)
    for v in values:
        assert v is None or RANGES[key].holds(v), (key, v)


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
