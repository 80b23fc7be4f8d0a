"""Helper processes: started from any caller, and dying with their parent.

Starting (`main_module_hidden`): `multiprocessing`'s spawn start method re-runs the
caller's `__main__` in the child (to find objects pickled from it). That fails from
`python -` (no file to re-run) and recurses in a script without an `if __name__ ==
"__main__":` guard. The processes mobivio starts run library functions on library
objects only, so they are started with the main module hidden: the child never
imports the caller's script.

Dying: a worker calls `die_with_parent` first and puts its results with
`put_watched`, so no orphan is left after kill -9 of mobivio.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import queue as queue_module
import signal
import sys
from collections.abc import Iterator, MutableMapping
from typing import Any

logger = logging.getLogger(__name__)

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
POLL_S = 1.0
"""How often a blocked `put_watched` checks that its parent is alive, seconds."""


def die_with_parent(parent_pid: int) -> None:
    """Ask the kernel to SIGKILL this process when its parent dies (Linux), and exit
    now if the parent is already gone (it may die before the request is made)."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(1)


def put_watched(queue: Any, item: Any, parent_pid: int) -> None:
    """`queue.put(item)` that gives up, exiting the process, once the parent is gone
    (where the parent-death signal is not available: a full queue would block for
    ever)."""
    while True:
        try:
            queue.put(item, timeout=POLL_S)
            return
        except queue_module.Full:
            if os.getppid() != parent_pid:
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


def main_module_hidden() -> contextlib.AbstractContextManager[None]:
    """While a child process is being started, make `__main__` look interactive."""
    main = sys.modules.get("__main__")
    if main is None:
        return contextlib.nullcontext()
    return patched(main.__dict__, {"__file__": DELETE, "__spec__": None})
