"""Bounded YAML parsing: every YAML mobivio reads goes through `parse_yaml`.

`yaml.safe_load` is safe from code execution but not from alias bombs: nine
anchors that each alias the previous one nine times expand to 9^9 nodes (and the
`<<` merge key copies mappings, so the expansion is real memory). The node graph is
composed first, its expanded size counted with memoization (linear in the file),
and a document over `MAX_NODES` is rejected before any Python object is built.
"""

from __future__ import annotations

from typing import Any

import yaml

from .errors import InputError

MAX_BYTES = 8 << 20
"""Largest YAML text read (bytes); configs and sensor files are a few kB."""
MAX_NODES = 200_000
"""Largest expanded node count (aliases counted once per use)."""


def _expanded_size(root: yaml.Node) -> int:
    """Node count with every alias expanded, without expanding (memoized by id)."""
    sizes: dict[int, int] = {}
    visiting: set[int] = set()  # a recursive alias counts as one node
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        if id(node) in sizes:
            continue
        if isinstance(node, yaml.ScalarNode):
            sizes[id(node)] = 1
            continue
        items: list[yaml.Node] = (
            [x for pair in node.value for x in pair]
            if isinstance(node, yaml.MappingNode)
            else list(node.value)
        )
        if children_done:
            total = 1 + sum(sizes.get(id(x), 1) for x in items)
            sizes[id(node)] = min(total, MAX_NODES + 1)
            continue
        if id(node) in visiting:
            continue
        visiting.add(id(node))
        stack.append((node, True))
        stack.extend((x, False) for x in items if id(x) not in sizes)
    return sizes[id(root)]


def _line(exc: yaml.YAMLError) -> str:
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return f"line {mark.line + 1}: {problem}" if mark is not None else str(problem)


def parse_yaml(
    text: str, where: str, loader: type[yaml.SafeLoader] = yaml.SafeLoader
) -> Any:
    """Parse one YAML document; InputError (one line, with the line number) if it is
    not YAML, too large, or an alias bomb."""
    if len(text) > MAX_BYTES:
        raise InputError(
            f"{where}: {len(text)} bytes of YAML, more than the {MAX_BYTES} allowed"
        )
    if "\x00" in text:
        raise InputError(f"{where}: not a text file (NUL bytes)")
    parser = loader(text)
    try:
        node = parser.get_single_node()
        if node is None:
            return None
        if _expanded_size(node) > MAX_NODES:
            raise InputError(
                f"{where}: YAML aliases expand to more than {MAX_NODES} nodes;"
                " write the values out instead of nesting anchors"
            )
        return parser.construct_document(node)
    except yaml.YAMLError as exc:
        raise InputError(f"{where}: not valid YAML ({_line(exc)})") from None
    except RecursionError:
        raise InputError(f"{where}: YAML nested too deeply") from None
    finally:
        parser.dispose()


def read_yaml_file(path: Any, loader: type[yaml.SafeLoader] = yaml.SafeLoader) -> Any:
    """`parse_yaml` of a file's text; InputError if it is not UTF-8 text."""
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_BYTES + 1)
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a UTF-8 text file") from None
    return parse_yaml(text, str(path), loader)
