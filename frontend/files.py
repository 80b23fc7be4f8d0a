"""Files written atomically: each is written to a temporary beside it and renamed
over it, so a reader sees the old file or the new one, never a part (folders:
`datasets/atomic.py`). Light to import: the frontend's child process writes its
track table with it."""

from __future__ import annotations

import contextlib
import os
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np


@contextlib.contextmanager
def replaced(path: Path, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path beside `path` to write to: renamed over `path` when the block
    ends, removed if it fails."""
    path = Path(path)
    tmp = path.with_name(path.name + suffix)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


@contextlib.contextmanager
def npz_file(path: Path) -> Iterator[zipfile.ZipFile]:
    """A `.npz` written atomically (np.load reads it; entries by `npz_array`).
    Deflated at zlib's fastest level: np.savez_compressed's default level took 0.24 s
    for a 30 s tablet track table at the end of every run, level 1 takes 0.08 s for
    4 % more bytes (timed in a run's write,
    docs/log/2026-12-24-speed-sessions-7-21.md)."""
    with (
        replaced(path, ".tmp.npz") as tmp,
        zipfile.ZipFile(
            tmp, "w", zipfile.ZIP_DEFLATED, allowZip64=True, compresslevel=1
        ) as zf,
    ):
        yield zf


def npz_array(zf: zipfile.ZipFile, name: str, array: np.ndarray) -> None:
    """One array of an `npz_file`, as np.savez writes it."""
    with zf.open(f"{name}.npy", "w", force_zip64=True) as out:
        np.lib.format.write_array(out, np.asanyarray(array), allow_pickle=False)
