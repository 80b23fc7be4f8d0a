"""Sequence readers, chosen by what a path holds.

A reader is a pair of functions: `detect(path) -> bool` (cheap: looks at names, reads
no data) and `load(path) -> Sequence` (a self-describing `Sequence`: calibration,
ground truth if any, the IMU noise if the source states one). A new format is one
module that calls `register_reader` at import, plus its test; the built-in readers are
imported by `frontend.datasets`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..errors import MissingInputError
from ..types import Sequence


@dataclass(frozen=True)
class Reader:
    """One sequence format."""

    name: str
    detect: Callable[[Path], bool]
    load: Callable[[Path], Sequence]
    description: str = ""


_READERS: dict[str, Reader] = {}


def register_reader(
    name: str,
    detect: Callable[[Path], bool],
    load: Callable[[Path], Sequence],
    description: str = "",
) -> Reader:
    """Add (or replace, by name) a sequence format; the first detecting reader wins."""
    reader = Reader(name, detect, load, description)
    _READERS[name] = reader
    return reader


def unregister_reader(name: str) -> None:
    """Remove a format (tests register throwaway ones)."""
    _READERS.pop(name, None)


def readers() -> tuple[Reader, ...]:
    """The registered formats, in registration order."""
    return tuple(_READERS.values())


def find_reader(path: Path) -> Reader | None:
    """The reader for what `path` holds, or None."""
    path = Path(path)
    return next((r for r in _READERS.values() if r.detect(path)), None)


def is_sequence(path: Path) -> bool:
    """True when some registered reader recognizes `path`."""
    return find_reader(path) is not None


def load_sequence(path: Path) -> Sequence:
    """Load a sequence with the reader that recognizes `path`."""
    path = Path(path)
    if not path.exists():
        raise MissingInputError(f"{path}: sequence folder not found")
    reader = find_reader(path)
    if reader is None:
        known = "; ".join(f"{r.name} ({r.description})" for r in _READERS.values())
        raise MissingInputError(
            f"{path}: not a sequence in any known format; expected one of: {known}"
        )
    return reader.load(path)
