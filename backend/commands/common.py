"""Helpers shared by subcommands: config layering and output folders."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from frontend.config import load_yaml, merge, parse_overrides
from frontend.datasets.atomic import OutputClaim, claim_output


def add_config_options(
    parser: argparse.ArgumentParser,
    what: str,
    example: str,
    overwrite_help: str = "replace the output folder if it exists",
) -> None:
    """The options every configurable subcommand shares: --config, --set,
    --overwrite."""
    parser.add_argument("--config", type=Path, help=f"YAML of {what} keys")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"override one key, e.g. --set {example} (repeatable)",
    )
    parser.add_argument("--overwrite", action="store_true", help=overwrite_help)


def absolutize(data: dict[str, Any], keys: set[str], base_dir: Path) -> dict[str, Any]:
    """Copy of `data` with relative paths under `keys` made relative to `base_dir`."""
    out: dict[str, Any] = {}
    for k, v in data.items():
        if isinstance(v, dict):
            out[k] = absolutize(v, keys, base_dir)
        elif k in keys and isinstance(v, str) and v and not Path(v).is_absolute():
            out[k] = str((base_dir / v).resolve())
        else:
            out[k] = v
    return out


def layered_config(
    files: list[Path], overrides: list[str], path_keys: set[str]
) -> dict[str, Any]:
    """Merge YAML files in order, then `--set` overrides; relative paths per source."""
    data: dict[str, Any] = {}
    for path in files:
        data = merge(data, absolutize(load_yaml(path), path_keys, path.parent))
    return merge(data, absolutize(parse_overrides(overrides), path_keys, Path.cwd()))


def check_output_dir(path: Path, overwrite: bool) -> OutputClaim:
    """Claim an output folder for this command: refuse to replace an existing one
    unless asked to, and fail if another mobivio process is writing it (the claim is
    released when the command ends, see `backend.cli.main`)."""
    return claim_output(path, overwrite)
