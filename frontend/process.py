"""Helper processes: started from any caller, and dying with their parent.

Starting (`main_module_hidden`): `multiprocessing`'s spawn start method re-runs the
caller's `__main__` in the child (to find objects pickled from it). That fails from
`python -` (no file to re-run) and recurses in a script without an `if __name__ ==
"__main__":` guard. The processes mobivio starts run library functions on library
objects only, so they are started with the main module hidden: the child never
imports the caller's script. Where there is one (POSIX) they come from a fork server
(`child_context`) that has imported the frontend once: a spawned child spent ~0.6 s
importing before its first frame, a forked one starts in milliseconds. `warm_up`
starts the server early, beside the caller's own imports.

Dying: a worker calls `die_with_parent` first (the parent-death signal, and a watch
on the parent's pid) and puts its results with `put_watched`, so no orphan is left
after kill -9 of mobivio.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import multiprocessing
import os
import queue as queue_module
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, MutableMapping
from pathlib import Path
from typing import Any

logger = logging.getLogger(__name__)

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
POLL_S = 1.0
"""How often a child checks that its parent is alive, seconds."""


def die_with_parent(parent_pid: int) -> None:
    """Exit once process `parent_pid` is gone: now if it already is (it may die
    before this runs), else within `POLL_S` (a watchdog thread). Where the kernel
    parent is that process (a spawned child, Linux) its death also SIGKILLs this one
    at once. A fork server's child has the server as its kernel parent, and the
    server lives as long as its children (each holds its alive pipe), hence the
    watchdog: without it a child blocked on a full queue would keep both for ever."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if not _alive(parent_pid):
        os._exit(1)

    def watch() -> None:
        while _alive(parent_pid):
            time.sleep(POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def _alive(pid: int) -> bool:
    """Whether process `pid` exists (a forkserver's child has the server, not the
    process that asked for it, as its parent)."""
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, PermissionError):  # gone, or its number reused
        return False
    return True


def put_watched(queue: Any, item: Any, parent_pid: int) -> None:
    """`queue.put(item)` that gives up, exiting the process, once the parent is gone
    (where the parent-death signal is not available: a full queue would block for
    ever)."""
    while True:
        try:
            queue.put(item, timeout=POLL_S)
            return
        except queue_module.Full:
            if not _alive(parent_pid):
                logger.warning("parent process %d is gone; frontend exits", parent_pid)
                os._exit(1)


DELETE = object()
"""A value for `patched`: remove the key while patched."""


@contextlib.contextmanager
def patched(
    mapping: MutableMapping[str, Any], changes: dict[str, Any]
) -> Iterator[None]:
    """Apply `changes` to `mapping` (`DELETE` removes a key), then restore it."""
    saved = {k: mapping.get(k, DELETE) for k in changes}
    for k, v in changes.items():
        if v is DELETE:
            mapping.pop(k, None)
        else:
            mapping[k] = v
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is DELETE:
                mapping.pop(k, None)
            else:
                mapping[k] = v


PRELOAD = ["frontend.tracking.worker", "scipy.spatial"]
"""What the fork server imports once, so that its children start with it."""


OWNER_FILE = "mobivio-owner"
"""In a `pymp-*` folder: the pid (and Linux start time) of the mobivio process that
made it."""

_swept = False


def _start_time(pid: int) -> str:
    """The process's start time (Linux /proc, clock ticks since boot), "" elsewhere:
    with the pid it names one process even when pids are reused."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return ""


def _exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's: alive
        return True
    return True


def mark_temp_dir() -> None:
    """Make this process's multiprocessing folder (`pymp-*` in the temporary folder:
    the fork server's socket) now, marked with its owner. A process killed with -9
    cannot remove it (multiprocessing does at a normal exit); the next mobivio start
    removes marked folders whose owner is gone (`sweep_stale_temp_dirs`)."""
    from multiprocessing import util

    marker = Path(util.get_temp_dir()) / OWNER_FILE
    if not marker.exists():
        with contextlib.suppress(OSError):
            marker.write_text(f"{os.getpid()} {_start_time(os.getpid())}\n")


def sweep_stale_temp_dirs() -> int:
    """Remove the `pymp-*` folders of mobivio processes that are gone (marked by
    `mark_temp_dir`; unmarked ones, other programs', are never touched); returns how
    many."""
    removed = 0
    for marker in Path(tempfile.gettempdir()).glob(f"pymp-*/{OWNER_FILE}"):
        try:
            pid_text, _, start = marker.read_text().strip().partition(" ")
            pid = int(pid_text)
        except (OSError, ValueError):
            continue
        if pid == os.getpid() or (_exists(pid) and _start_time(pid) == start):
            continue
        shutil.rmtree(marker.parent, ignore_errors=True)
        removed += 1
    if removed:
        logger.debug("removed %d multiprocessing folders of killed runs", removed)
    return removed


def child_context() -> Any:
    """The start method for mobivio's helper processes: a fork server where there is
    one (POSIX), else spawn. A spawned child imports numpy, OpenCV, scipy and the
    frontend before its first frame (~0.6 s); the fork server imports them once, in
    a process of its own, and forks each child from that clean, single-threaded
    state (a child forked from the caller would inherit GTSAM's and OpenCV's
    threads). The first call of a process sweeps the multiprocessing folders that
    killed mobivio processes left, and marks this one's."""
    global _swept
    if not _swept:
        _swept = True
        sweep_stale_temp_dirs()
        mark_temp_dir()
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    return ctx


def warm_up() -> None:
    """Start the fork server now, so that its imports run beside the caller's own
    (the first child is then forked in milliseconds)."""
    ctx = child_context()
    if ctx.get_start_method() == "forkserver":
        from multiprocessing import forkserver

        with starting_child():
            forkserver.ensure_running()


OPENCV_POOL_ENV = {
    "OPENCV_THREAD_POOL_ACTIVE_WAIT_WORKER": "0",
    "OPENCV_THREAD_POOL_ACTIVE_WAIT_MAIN": "0",
}
"""OpenCV's thread pool (pthreads, the wheels' framework) in helper processes: its
threads sleep between jobs instead of spinning. With spinning, a second OpenCV thread
in the frontend burnt ~50 % more CPU, which the smoother beside it lacks; without it,
the frontend alone is 12-18 % faster for 0-8 % more CPU, with the same tracks
(docs/results.md, "Speed", "More cores"). OpenCV reads these once, as cv2 loads: only
a fresh interpreter (the fork server, a spawned child) sees them. A value the user
set is kept."""


@contextlib.contextmanager
def starting_child() -> Iterator[None]:
    """While a child process or the fork server is being started: `__main__` looks
    interactive (`main_module_hidden`) and the environment carries
    `OPENCV_POOL_ENV`."""
    unset = {k: v for k, v in OPENCV_POOL_ENV.items() if k not in os.environ}
    with main_module_hidden(), patched(os.environ, unset):
        yield


def main_module_hidden() -> contextlib.AbstractContextManager[None]:
    """While a child process is being started, make `__main__` look interactive."""
    main = sys.modules.get("__main__")
    if main is None:
        return contextlib.nullcontext()
    return patched(main.__dict__, {"__file__": DELETE, "__spec__": None})
