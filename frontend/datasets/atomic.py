"""Atomic outputs: a folder or file appears complete or not at all, one writer at a
time.

A writer first claims its output folder (`claim_output`): an exclusive lock on
`.<name>.lock` next to it (a second mobivio writing the same folder fails at once),
and a staging folder `.<name>.tmp-<pid>/` holding `out/` (what becomes the folder)
and `work/` (temporaries of the computation, e.g. the frontend's track table). The
lock holder removes staging folders of killed writers, with a warning. At commit a
folder that appeared after the claim is replaced only if the claim allowed it
(`--overwrite`); otherwise the new result is kept beside it and named in the error.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import fcntl
import json
import logging
import math
import os
import shutil
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..files import replaced

logger = logging.getLogger(__name__)


class OutputBusyError(InputError):
    """Another process holds the output folder's lock."""


@dataclass
class OutputClaim:
    """This process's right to write `out_dir` (see the module docstring)."""

    out_dir: Path
    replace_ok: bool  # may an existing folder be replaced at commit
    lock_path: Path
    lock_fd: int
    staging: Path  # .<name>.tmp-<pid>
    created: list[Path]  # parent folders made by the claim, removed if left empty

    @property
    def work_dir(self) -> Path:
        """Temporaries of the computation, removed with the claim."""
        path = self.staging / "work"
        path.mkdir(parents=True, exist_ok=True)
        return path


_CLAIMS: dict[str, OutputClaim] = {}
atexit.register(lambda: release_all())  # a process that ends normally leaves no lock


def _lock(lock_path: Path, out_dir: Path) -> int:
    while True:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise OutputBusyError(
                f"{out_dir}: another mobivio process (pid {holder}) is writing it;"
                " wait for it to finish or choose another output folder"
            ) from None
        try:  # the file may have been unlinked by its previous holder meanwhile
            same = os.stat(lock_path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            return fd
        os.close(fd)


def _remove_stale(out_dir: Path) -> None:
    for stale in sorted(out_dir.parent.glob(f".{out_dir.name}.tmp-*")):
        logger.warning("%s: removing the temporary folder of a killed run", stale)
        shutil.rmtree(stale, ignore_errors=True)


def _real_inputs(inputs: Iterable[Path | None]) -> Iterator[tuple[Path, Path]]:
    """(as given, resolved) of the inputs that exist: a preset name (`--config
    phone`) or an option left out is no file."""
    for given in inputs:
        if given is not None and os.path.lexists(given):
            yield Path(given), Path(os.path.realpath(given))


def check_not_input(out: Path, inputs: Iterable[Path | None]) -> None:
    """InputError if `out` is one of `inputs` or holds one: replacing it would delete
    what the command reads."""
    out_real = Path(os.path.realpath(out))
    for given, real in _real_inputs(inputs):
        if real == out_real or out_real in real.parents:
            what = "is" if real == out_real else "holds"
            raise InputError(
                f"{out}: {what} the input {given}; choose an output outside it"
            )


def check_file_not_input(
    path: Path, inputs: Iterable[Path | None], own_names: Iterable[str] = ()
) -> None:
    """InputError if the file `path` is one of `inputs`, or an existing file named
    in `own_names` (a run folder's own files) directly inside an input folder."""
    real = Path(os.path.realpath(path))
    names = set(own_names)
    for given, inp in _real_inputs(inputs):
        own = real.parent == inp and real.name in names and real.exists()
        if real == inp or own:
            raise InputError(
                f"{path}: would replace {'the input' if real == inp else 'a file of'}"
                f" {given}; write it elsewhere"
            )


def claim_output(
    out_dir: Path, overwrite: bool, inputs: Iterable[Path | None] = ()
) -> OutputClaim:
    """Lock `out_dir` for this process until `release` (re-entrant per process).

    InputError if it exists and `overwrite` is false, if it is not a folder, if it is
    or holds one of `inputs` (the command's input files and folders), if it cannot be
    written there, or if another process holds it.
    """
    out_dir = Path(os.path.abspath(out_dir))
    check_not_input(out_dir, inputs)
    if str(out_dir) in _CLAIMS:
        return _CLAIMS[str(out_dir)]
    created = [p for p in out_dir.parents if not p.exists()]
    lock_path = out_dir.with_name(f".{out_dir.name}.lock")
    try:
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        fd = _lock(lock_path, out_dir)
    except OSError as exc:
        _remove_empty(created)
        raise InputError(
            f"{out_dir}: cannot write there ({exc.strerror or exc});"
            " choose another output folder"
        ) from None
    except BaseException:
        _remove_empty(created)
        raise
    claim = OutputClaim(
        out_dir,
        overwrite,
        lock_path,
        fd,
        out_dir.with_name(f".{out_dir.name}.tmp-{os.getpid()}"),
        created,
    )
    try:
        if os.path.lexists(out_dir) and not overwrite:
            raise InputError(
                f"{out_dir}: already exists; pass --overwrite to replace it"
            )
        if os.path.lexists(out_dir) and not out_dir.is_dir():
            raise InputError(f"{out_dir}: exists and is not a folder")
        _remove_stale(out_dir)
    except BaseException:
        _unlock(claim)
        raise
    _CLAIMS[str(out_dir)] = claim
    return claim


def _remove_empty(folders: list[Path]) -> None:
    for folder in folders:  # deepest first
        with contextlib.suppress(OSError):
            folder.rmdir()


def _unlock(claim: OutputClaim) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.unlink(claim.lock_path)
    os.close(claim.lock_fd)
    _remove_empty(claim.created)


def release(claim: OutputClaim) -> None:
    """Remove the staging folder and the lock."""
    if _CLAIMS.pop(str(claim.out_dir), None) is None:
        return
    shutil.rmtree(claim.staging, ignore_errors=True)
    _unlock(claim)


def release_all() -> None:
    """Release every claim of this process (the CLI does this on exit)."""
    for claim in reversed(list(_CLAIMS.values())):  # a later one may sit inside
        release(claim)


def _commit(claim: OutputClaim, staged: Path) -> None:
    out_dir = claim.out_dir
    if os.path.lexists(out_dir) and claim.replace_ok:
        old = claim.staging / "old"
        os.replace(out_dir, old)
        os.replace(staged, out_dir)
        shutil.rmtree(old)
        return
    try:
        if os.path.lexists(out_dir):
            raise FileExistsError(errno.EEXIST, "exists", str(out_dir))
        os.rename(staged, out_dir)  # fails on a non-empty folder that appeared
    except OSError as exc:
        if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY, errno.ENOTDIR):
            raise
        kept = out_dir.with_name(f"{out_dir.name}.new-{os.getpid()}")
        os.replace(staged, kept)
        raise InputError(
            f"{out_dir}: appeared while this run was writing (not replaced without"
            f" --overwrite); this run's result is in {kept}"
        ) from None


@contextlib.contextmanager
def atomic_dir(out_dir: Path) -> Iterator[Path]:
    """Yield an empty staging folder; on success it becomes `out_dir`.

    Uses this process's claim on `out_dir` if it has one (its `overwrite` decides
    whether a folder that appeared meanwhile is replaced); else claims it for the
    duration, replacing an existing folder. On any exception the staging folder is
    removed and `out_dir` is left as it was.
    """
    key = os.path.abspath(out_dir)
    own = key not in _CLAIMS
    claim = claim_output(Path(key), overwrite=True) if own else _CLAIMS[key]
    staged = claim.staging / "out"
    shutil.rmtree(staged, ignore_errors=True)
    staged.mkdir(parents=True)
    try:
        yield staged
        _commit(claim, staged)
    except BaseException:
        shutil.rmtree(staged, ignore_errors=True)
        raise
    finally:
        if own:
            release(claim)


def write_text_atomic(path: Path, text: str) -> None:
    """Write a text file (UTF-8) through a temporary file and a rename."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write a file through a temporary file and a rename."""
    with replaced(path) as tmp:
        tmp.write_bytes(data)


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def json_text(data: Any) -> str:
    """Strict JSON (non-finite numbers become null, which every parser reads)."""
    return json.dumps(_finite(data), indent=1, allow_nan=False)
