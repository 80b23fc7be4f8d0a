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
from collections.abc import Iterator, MutableMapping
from typing import Any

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
