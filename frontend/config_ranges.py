"""Allowed ranges of numeric config fields, declared next to each field.

A numeric field states its range where it is declared, as dataclass field metadata:

    lag_s: float = ranged(5.0, pos(3600))
    \"\"\"Fixed-lag window length in seconds.\"\"\"

`from_dict` checks every value it builds against it (`check_value`, `check_order`).
Every number must also be finite. Tuples are checked per item. A test walks every
config class and fails on a numeric field without a range.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple, TypeVar

from .errors import InputError

T = TypeVar("T")


class Range(NamedTuple):
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    """True: the value must be strictly greater than `low`."""

    def holds(self, x: float) -> bool:
        above = x > self.low if self.low_open else x >= self.low
        return above and x <= self.high

    def text(self) -> str:
        low = f"> {self.low:g}" if self.low_open else f">= {self.low:g}"
        if math.isinf(self.high):
            return low
        return f"{low} and <= {self.high:g}"


def pos(high: float = math.inf) -> Range:
    return Range(0.0, high, True)


def nonneg(high: float = math.inf) -> Range:
    return Range(0.0, high)


def between(low: float, high: float) -> Range:
    return Range(low, high)


ANY = Range()
UNIT = between(0.0, 1.0)
ANGLE = between(0.0, 180.0)
DAY_S = 86_400.0
COUNT = between(1, 1_000_000)
SEED = between(0, 2**32 - 1)
WINDOW_PX = between(3, 101)


class Limits(NamedTuple):
    """What a numeric field accepts (stored in its metadata under `LIMITS`)."""

    range: Range
    """Allowed values (of each item, for a tuple)."""
    lengths: tuple[int, ...] | None = None
    """Allowed numbers of items of a tuple (None: any)."""
    increasing: bool = False
    """A tuple whose items must not decrease (a (low, high) range)."""
    at_least: str | None = None
    """Another field of the class this one must not be smaller than (a min, max
    pair), checked on the built config."""


LIMITS = "limits"
"""The dataclass field metadata key of a field's `Limits`."""


def ranged(
    default: T,
    allowed: Range,
    *,
    lengths: tuple[int, ...] | None = None,
    increasing: bool = False,
    at_least: str | None = None,
) -> T:
    """A dataclass field with `default` whose values must be in `allowed` (see
    `Limits` for the rest)."""
    limits = Limits(allowed, lengths, increasing, at_least)
    return dataclasses.field(default=default, metadata={LIMITS: limits})


def limits_of(f: dataclasses.Field) -> Limits | None:
    """The `Limits` a field was declared with (None: not a `ranged` field)."""
    return f.metadata.get(LIMITS)


def check_value(limits: Limits | None, value: Any, where: str) -> None:
    """InputError if a numeric `value` is not finite or outside its range, or a tuple
    has the wrong number of items or (a range) decreases."""
    if isinstance(value, tuple) and limits is not None:
        n = limits.lengths
        if n is not None and len(value) not in n:
            want = f"{n[0]}" if len(n) == 1 else f"{n[0]} to {n[-1]}"
            raise InputError(f"{where}: {len(value)} values given; it takes {want}")
        if limits.increasing and list(value) != sorted(value):
            raise InputError(
                f"{where}: {list(value)} decreases; give the range from low to high"
            )
    items = value if isinstance(value, tuple) else (value,)
    for x in items:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            continue
        if not math.isfinite(x):
            raise InputError(f"{where}: {x} is not a finite number")
        if limits is not None and not limits.range.holds(x):
            raise InputError(
                f"{where}: {x:g} is out of range; use a value {limits.range.text()}"
            )


def check_order(conf: Any, where: str) -> None:
    """InputError if a (min, max) pair of config `conf` is reversed."""
    for f in dataclasses.fields(conf):
        limits = limits_of(f)
        if limits is None or limits.at_least is None:
            continue
        small, large = limits.at_least, f.name
        a, b = getattr(conf, small), getattr(conf, large)
        if a is not None and b is not None and a > b:
            raise InputError(
                f"{where}: {small} = {a:g} exceeds {large} = {b:g}; swap or fix them"
            )
