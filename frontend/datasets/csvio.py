"""Numeric CSV reading with errors that name the file and line."""

from __future__ import annotations

import gzip
import io
import warnings
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, MissingInputError
from ..geometry import matrix_from_quat_wxyz


def open_text(path: Path) -> io.TextIOBase:
    """Open a text file, transparently decompressing `.gz`."""
    if not path.is_file():
        raise MissingInputError(f"{path}: file not found")
    if path.suffix == ".gz":  # decompressed whole, so a damaged file fails here
        try:
            text = gzip.decompress(path.read_bytes()).decode("utf-8")
        except (gzip.BadGzipFile, EOFError, zlib.error) as exc:
            raise InputError(
                f"{path}: not a complete gzip file ({exc}); re-copy or re-compress it"
            ) from None
        except UnicodeDecodeError as exc:
            raise InputError(f"{path}: not a text file ({exc.reason})") from None
        return io.StringIO(text)
    return open(path, encoding="utf-8")


def _first_bad_line(path: Path, num_cols: int, delimiter: str | None, skip: int) -> str:
    with open_text(path) as f:
        for lineno, line in enumerate(f, start=1):
            text = line.strip()
            if lineno <= skip or not text or text.startswith("#"):
                continue
            fields = text.split(delimiter) if delimiter else text.split()
            if len(fields) != num_cols:
                return f"line {lineno} has {len(fields)} columns, expected {num_cols}"
            for field in fields:
                try:
                    float(field)
                except ValueError:
                    return f"line {lineno}: {field.strip()!r} is not a number"
    return "unreadable rows"


def read_numeric_csv(
    path: Path,
    num_cols: int,
    delimiter: str | None = ",",
    skip_rows: int = 0,
    int_first_column: bool = False,
    allow_nan: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Read a numeric table, skipping `#` comments and `skip_rows` header lines
    (numpy counts the comments among them); NaN only with `allow_nan`.

    Returns:
        The first column (int64 when `int_first_column`, e.g. nanoseconds, which
        float64 cannot hold exactly) and the other columns as (N, num_cols - 1) float64.
    """
    try:
        with open_text(path) as f:
            text = f.read()
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text file ({exc.reason})") from None
    kwargs: dict[str, Any] = {
        "delimiter": delimiter,
        "comments": "#",
        "skiprows": skip_rows,
        "ndmin": 2,
    }
    try:
        with warnings.catch_warnings():  # an empty file is reported below, in a line
            warnings.filterwarnings("ignore", "loadtxt: input contained no data")
            values = np.loadtxt(io.StringIO(text), dtype=np.float64, **kwargs)
        first = values[:, 0]
        if int_first_column and len(values):
            first = np.loadtxt(io.StringIO(text), dtype=np.int64, usecols=0, **kwargs)[
                :, 0
            ]
    except ValueError:
        where = _first_bad_line(path, num_cols, delimiter, skip_rows)
        raise InputError(f"{path}: {where}; fix or remove that row") from None
    if values.shape[0] == 0:
        raise InputError(f"{path}: no data rows")
    if values.shape[1] != num_cols:
        line = line_of_data_row(path, 0, skip_rows)
        raise InputError(
            f"{path}: line {line} has {values.shape[1]} columns, expected {num_cols}; "
            "check the file format (delimiter, column layout)"
        )
    if not np.all(np.isfinite(values) | (allow_nan & np.isnan(values))):
        row = int(np.flatnonzero(~np.isfinite(values).all(axis=1))[0])
        line = line_of_data_row(path, row, skip_rows)
        raise InputError(f"{path}: line {line}: NaN or infinite value; remove that row")
    return first, values[:, 1:]


def line_of_data_row(path: Path, row: int, skip_rows: int = 0) -> int:
    """1-based file line of 0-based data row `row` (after headers and comments)."""
    seen = -1
    with open_text(path) as f:
        for lineno, line in enumerate(f, start=1):
            text = line.strip()
            if lineno <= skip_rows or not text or text.startswith("#"):
                continue
            seen += 1
            if seen == row:
                return lineno
    return -1


def check_increasing(
    path: Path, t: np.ndarray, what: str = "timestamps", skip_rows: int = 0
) -> None:
    """Raise InputError naming the file line where `t` first fails to increase."""
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        line = line_of_data_row(path, i, skip_rows)
        raise InputError(
            f"{path}: line {line}: {what} not increasing ({t[i - 1]} then {t[i]}); "
            "sort the file and remove duplicate rows"
        )


def rotations_from_rows(path: Path, quat_wxyz: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations of quaternion rows; InputError naming the file line of a
    zero or non-finite quaternion."""
    norm = np.linalg.norm(quat_wxyz, axis=1)
    bad = np.flatnonzero(~np.isfinite(norm) | (norm < 1e-6))
    if bad.size:
        line = line_of_data_row(path, int(bad[0]))
        raise InputError(
            f"{path}: line {line}: quaternion {quat_wxyz[bad[0]].tolist()} has zero"
            " norm; fix or remove that row"
        )
    return matrix_from_quat_wxyz(quat_wxyz)


def check_nonnegative(path: Path, t: np.ndarray, what: str = "timestamps") -> None:
    """Raise InputError naming the file line of the first negative time stamp."""
    bad = np.flatnonzero(t < 0)
    if bad.size:
        line = line_of_data_row(path, int(bad[0]))
        raise InputError(
            f"{path}: line {line}: negative {what} ({t[bad[0]]}); stamps count from"
            " an epoch and must be >= 0"
        )
