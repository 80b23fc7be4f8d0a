"""Bounded YAML: alias bombs and huge documents are refused before expansion."""

from __future__ import annotations

import time

import pytest

from frontend.errors import InputError
from frontend.safe_yaml import MAX_NODES, parse_yaml


def bomb(levels: int, width: int = 9) -> str:
    lines = ["a0: &a0 {x: 1, y: [1, 2, 3]}"]
    for i in range(1, levels + 1):
        refs = ", ".join(f"k{j}: *a{i - 1}" for j in range(width))
        lines.append(f"a{i}: &a{i} {{{refs}}}")
    return "\n".join(lines) + f"\ntop: {{<<: *a{levels}}}\n"


def test_bomb_refused_fast():
    """9^9 expanded nodes: refused in well under a second (the unbounded loader
    took 52-86 s to run out of memory)."""
    start = time.perf_counter()
    with pytest.raises(InputError, match="aliases expand"):
        parse_yaml(bomb(9), "x.yaml")
    assert time.perf_counter() - start < 2.0


def test_small_aliases_still_work():
    """Ordinary anchors (a shared block used twice) still parse and expand."""
    data = parse_yaml(bomb(2, 3), "x.yaml")
    assert data["a2"]["k0"]["k1"] == {"x": 1, "y": [1, 2, 3]}
    assert data["top"]["k2"]["k0"]["y"] == [1, 2, 3]
    # the limit is the expanded size: 3 levels of 9 is 9^3 * 5 nodes
    assert MAX_NODES > 9**3 * 5


def test_recursive_alias_and_errors():
    data = parse_yaml("a: &a [1, *a]\n", "x.yaml")
    assert data["a"][1] is data["a"]
    with pytest.raises(InputError, match=r"\(line 3: "):
        parse_yaml("a: 1\nb: [1,\n", "x.yaml")
    with pytest.raises(InputError, match="NUL"):
        parse_yaml("a: \x00", "x.yaml")
