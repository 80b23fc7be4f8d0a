"""Containment of names read from files: a name never leads outside its folder.

Names that come from inside input files (an experiment's `name:`, a sequence
`label:`, an image name in `data.csv`) become path components. They are checked
lexically (`checked_name`: one plain component) and, where mobivio writes or
deletes, the resolved path is checked against the resolved folder (`inside`), which
also catches a symlink planted in the output folder.
"""

from __future__ import annotations

from pathlib import Path

from .errors import InputError

MAX_NAME_LENGTH = 200
"""Longest accepted name (characters); file systems allow 255 bytes."""


def checked_name(name: object, where: str) -> str:
    """`name` if it is one plain path component; InputError naming `where` else.

    Rejected: empty, `.`/`..`, absolute, any `/` or `\\`, NUL, a leading `.` (hidden
    names are mobivio's temporaries) and names longer than `MAX_NAME_LENGTH`.
    """
    text = name if isinstance(name, str) else None
    bad = (
        text is None
        or not text.strip()
        or text in (".", "..")
        or any(c in text for c in "/\\\x00")
        or text.startswith(".")
        or len(text) > MAX_NAME_LENGTH
    )
    if bad:
        raise InputError(
            f"{where}: {name!r} is not a plain folder or file name; use letters,"
            " digits, '-', '_' (no '/', '..', leading '.' or absolute path)"
        )
    assert text is not None
    return text


def inside(path: Path, root: Path, where: str) -> Path:
    """`path` resolved, if it lies inside `root` (resolved); InputError else."""
    resolved = Path(path).resolve()
    base = Path(root).resolve()
    if resolved != base and base not in resolved.parents:
        raise InputError(
            f"{where}: {path} resolves to {resolved}, outside {base}; remove the"
            " symlink or rename the entry"
        )
    return resolved


def looks_like_path(value: str) -> bool:
    """Whether a name-or-path value (a preset, a device) names a file: it has a '/'
    or a .yaml/.yml suffix."""
    return "/" in value or Path(value).suffix in (".yaml", ".yml")


def path_in_file(value: str, folder: Path, where: str) -> Path:
    """A path written in a file in `folder`: an absolute one as it is (the author's
    explicit choice); a relative one taken from `folder`, and it must stay inside it
    (a name read from a file never leads outside the folder the user named)."""
    if Path(value).is_absolute():
        return Path(value)
    base = Path(folder).resolve()
    resolved = (base / value).resolve()
    if resolved != base and base not in resolved.parents:
        raise InputError(
            f"{where} {value!r} leads outside {base}; give a path inside that folder,"
            " or an absolute path"
        )
    return resolved
