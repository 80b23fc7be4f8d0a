"""Starting helper processes from any caller: a script, a notebook, `python -`.

`multiprocessing`'s spawn start method re-runs the caller's `__main__` in the child
(to find objects pickled from it). That fails from `python -` (no file to re-run) and
recurses in a script without an `if __name__ == "__main__":` guard. The processes
mobivio starts run library functions on library objects only, so they are started
with the main module hidden: the child never imports the caller's script.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator

_MISSING = object()


@contextlib.contextmanager
def main_module_hidden() -> Iterator[None]:
    """While a child process is being started, make `__main__` look interactive."""
    main = sys.modules.get("__main__")
    if main is None:
        yield
        return
    saved = {k: main.__dict__.get(k, _MISSING) for k in ("__file__", "__spec__")}
    main.__dict__.pop("__file__", None)
    main.__dict__["__spec__"] = None
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is _MISSING:
                main.__dict__.pop(k, None)
            else:
                main.__dict__[k] = v
