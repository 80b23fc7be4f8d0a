"""Every stage result is typed all the way down: the type hints of each result, and
of every dataclass it holds (recursively), name no `Any`, no `object`, no untyped
`dict` / `list` / `tuple` and no `dict[str, Any]`.

The stages covered are stated in `STAGES` (the public functions of
`backend.stages` that return a result) and the other public functions there in
`HELPERS`: a new function fails the test until it is put in one of them, and a new
stage is walked as soon as it is listed.
"""

from __future__ import annotations

import ast
import dataclasses
import enum
import importlib
import inspect
import sys
import types
import typing
from typing import Any

import pytest

import backend.stages as stages

STAGES: dict[str, tuple[str, ...]] = {
    # stage function -> the result classes it returns
    "simulate_sequence": ("Simulated",),
    "run_sequence": ("Run",),
    "sfm_sequence": ("Sfm",),
    "compare_runs": ("Comparison",),
    "run_and_compare": ("Run", "Sfm", "Comparison"),
    "characterize_imu": ("Characterization",),
    "track_sequence": ("Tracking",),
    "export_run": ("Export",),
    "evaluate_trajectories": ("Evaluation",),
    "imu_consistency": ("Consistency",),
    "characterize_sequence": ("MotionCharacterizationRun",),
}
HELPERS = {  # configs, inputs and checks the stages share: no results
    "config_layers", "as_sequence", "resolve_noise", "check_runnable",
    "resolve_timing", "simulator_config", "pipeline_config", "sfm_config_of",
    "longest_segment", "run_noise",
}  # fmt: skip
UNTYPED_ALLOWED = {
    # (dataclass, field) -> why it is not typed yet; the test fails once it is
    ("backend.vio.pipeline.RunResult", "calibration"): (
        "the estimator's calibration summary (vio.calibration.Refinement.summary),"
        " typed where it is written out (run_metrics.CalibrationMetrics); backend/vio"
        " is being redesigned (issue 39 item 1)"
    ),
}


def _type_checking_names(module: types.ModuleType) -> dict[str, Any]:
    """The names a module imports under `if TYPE_CHECKING:` (its lazily imported
    result types), imported here."""
    try:
        tree = ast.parse(inspect.getsource(module))
    except (OSError, TypeError):  # no source (a module made in a test)
        return {}
    names: dict[str, Any] = {}
    for node in tree.body:
        if isinstance(node, ast.If) and ast.unparse(node.test).endswith(
            "TYPE_CHECKING"
        ):
            code = compile(ast.Module(node.body, []), module.__file__ or "", "exec")
            scope = {"__name__": module.__name__, "__package__": module.__package__}
            exec(code, scope, names)
    return names


def hints(obj: Any) -> dict[str, Any]:
    module = sys.modules[obj.__module__]
    namespace = {**vars(module), **_type_checking_names(module)}
    return typing.get_type_hints(obj, namespace)


def untyped(tp: Any, where: str, seen: set[type]) -> list[str]:
    """What is not typed in `tp` (and the dataclasses it names), as `where: why`."""
    if tp is Any or tp is object:
        return [f"{where}: {tp}"]
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        return [x for a in args for x in untyped(a, where, seen)]
    if origin is typing.Literal:
        return []
    if tp in (dict, list, tuple, set, frozenset) or (
        origin in (dict, list, tuple, set, frozenset) and not args
    ):
        return [f"{where}: untyped {tp}"]
    if origin is not None:  # dict[str, X], list[X], tuple[X, ...], type[X]
        return [x for a in args if a is not Ellipsis for x in untyped(a, where, seen)]
    if isinstance(tp, str):
        return [f"{where}: unresolved {tp!r}"]
    if isinstance(tp, type) and dataclasses.is_dataclass(tp) and tp not in seen:
        seen.add(tp)
        name = f"{tp.__module__}.{tp.__qualname__}"
        found = hints(tp)
        out = []
        for f in dataclasses.fields(tp):
            problems = untyped(found[f.name], f"{name}.{f.name}", seen)
            if (name, f.name) in UNTYPED_ALLOWED:
                assert problems, f"{name}.{f.name} is typed now: drop it from the list"
                continue
            out += problems
        return out
    return []  # a class (numpy array, Path, enum, pycolmap model): its own type


def result_classes(function: Any) -> tuple[type, ...]:
    returned = hints(function)["return"]
    found = typing.get_args(returned) if typing.get_origin(returned) else (returned,)
    return tuple(found)


def test_every_public_function_of_the_stage_layer_is_listed():
    public = {
        name
        for name, f in inspect.getmembers(stages, inspect.isfunction)
        if f.__module__ == stages.__name__ and not name.startswith("_")
    }
    assert public == set(STAGES) | HELPERS, (
        "put the new function in STAGES (it returns a result) or HELPERS:"
        f" {sorted(public ^ (set(STAGES) | HELPERS))}"
    )


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_stage_results_are_typed_all_the_way_down(stage):
    classes = result_classes(getattr(stages, stage))
    assert tuple(c.__name__ for c in classes) == STAGES[stage]
    for cls in classes:
        assert dataclasses.is_dataclass(cls), f"{stage} returns {cls}, not a record"
        assert untyped(cls, cls.__name__, set()) == []


def test_every_result_class_of_the_stage_layer_is_a_stage_result():
    """A dataclass defined in backend/stages.py is some stage's result."""
    results = {name for names in STAGES.values() for name in names}
    defined = {
        name
        for name, c in inspect.getmembers(stages, inspect.isclass)
        if c.__module__ == stages.__name__ and dataclasses.is_dataclass(c)
    }
    assert defined <= results, sorted(defined - results)


def test_the_walk_rejects_what_is_not_typed():
    """The walk finds `Any`, `object`, bare and `dict[str, Any]` containers, also
    inside a nested record and under `X | None`."""

    @dataclasses.dataclass
    class Inner:
        numbers: dict[str, Any]

    @dataclasses.dataclass
    class Outer:
        a: Any
        b: object
        c: dict
        d: list | None
        e: Inner
        f: tuple[int, ...]
        g: dict[str, list[float]]
        h: enum.Enum

    module = types.ModuleType("fake_results")
    module.Any = Any  # type: ignore[attr-defined]
    module.Inner = Inner  # type: ignore[attr-defined]
    module.enum = enum  # type: ignore[attr-defined]
    Outer.__module__ = Inner.__module__ = module.__name__
    sys.modules[module.__name__] = module
    try:
        found = untyped(Outer, "Outer", set())
    finally:
        del sys.modules[module.__name__]
    where = [x.split(":")[0].split("<locals>.")[-1] for x in found]
    assert where == ["Outer.a", "Outer.b", "Outer.c", "Outer.d", "Inner.numbers"]


def test_every_stage_is_in_the_public_api():
    """`from backend import export_run` (and every other stage) works; moved names
    keep their old path (tests/test_imports.py, MOVED)."""
    backend = importlib.import_module("backend")
    for stage in STAGES:
        assert getattr(backend, stage) is getattr(stages, stage), stage
        assert stage in backend.__all__, stage
