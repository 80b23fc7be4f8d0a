"""Where shipped presets live, and how names in configs resolve to files."""

from __future__ import annotations

from pathlib import Path

from frontend.errors import MissingInputError

CONFIGS_DIR = Path(__file__).resolve().parent.parent / "configs"
DEFAULT_PIPELINE = CONFIGS_DIR / "pipeline" / "default.yaml"
"""The pipeline preset `mobivio run`, `compare` and experiments start from."""


def _named(kind: str, name_or_path: str) -> Path:
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.is_file():
            raise MissingInputError(f"{path}: {kind} file not found")
        return path
    candidate = CONFIGS_DIR / kind / f"{name_or_path}.yaml"
    if not candidate.is_file():
        known = sorted(p.stem for p in (CONFIGS_DIR / kind).glob("*.yaml"))
        raise MissingInputError(
            f"{kind} {name_or_path!r} not found; use a file path or one of:"
            f" {', '.join(known)}"
        )
    return candidate


def device_path(name_or_path: str) -> Path:
    """`asus_tf201` -> configs/devices/asus_tf201.yaml; a path is returned as is."""
    return _named("devices", name_or_path)


def sim_preset_path(name_or_path: str) -> Path:
    """`tablet` -> configs/sim/tablet.yaml."""
    return _named("sim", name_or_path)


def sim_presets() -> list[str]:
    return sorted(p.stem for p in (CONFIGS_DIR / "sim").glob("*.yaml"))
