"""Where shipped presets live, and how names in configs resolve to files.

The presets are the repository's top-level `configs/` folder. The wheel ships it as
the package `mobivio_configs` (pyproject maps the name onto the folder), found here
through `importlib.resources`; a source checkout that was never installed falls back
to the folder beside the code.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

from frontend.errors import MissingInputError


def _configs_dir() -> Path:
    try:
        root = importlib.resources.files("mobivio_configs")
    except ModuleNotFoundError:
        return Path(__file__).resolve().parent.parent / "configs"
    # an installed wheel or an editable install: a real folder, never a zip
    return Path(str(root))


CONFIGS_DIR = _configs_dir()
"""The shipped presets: devices/, sim/, experiments/, pipeline/."""


def _named(kind: str, name_or_path: str) -> Path:
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if path.is_dir():
            raise MissingInputError(f"{path}: is a folder; give a {kind} YAML file")
        if not path.is_file():
            raise MissingInputError(f"{path}: {kind} file not found")
        return path
    candidate = CONFIGS_DIR / kind / f"{name_or_path}.yaml"
    if not candidate.is_file():
        raise MissingInputError(
            f"{kind} {name_or_path!r} not found; use a file path or one of:"
            f" {', '.join(presets(kind))}"
        )
    return candidate


def presets(kind: str) -> list[str]:
    """Names of the shipped presets of one kind (`devices`, `sim`, `experiments`,
    `pipeline`)."""
    return sorted(p.stem for p in (CONFIGS_DIR / kind).glob("*.yaml"))


def device_path(name_or_path: str) -> Path:
    """`asus_tf201` -> configs/devices/asus_tf201.yaml; a path is returned as is."""
    return _named("devices", name_or_path)


def sim_preset_path(name_or_path: str) -> Path:
    """`tablet` -> configs/sim/tablet.yaml."""
    return _named("sim", name_or_path)


def experiment_path(name_or_path: str) -> Path:
    """`window_length` -> configs/experiments/window_length.yaml."""
    return _named("experiments", name_or_path)


def pipeline_path(name_or_path: str) -> Path:
    """`phone` -> configs/pipeline/phone.yaml; a path is returned as is."""
    return _named("pipeline", name_or_path)


def sim_presets() -> list[str]:
    return presets("sim")
