"""Helpers shared by subcommands: the common options and output folders."""

from __future__ import annotations

import argparse
from pathlib import Path

from frontend.errors import InputError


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


def config_file(args: argparse.Namespace) -> Path | None:
    """The --config file, if given."""
    return getattr(args, "config", None)


def check_output_dir(path: Path, overwrite: bool) -> None:
    """Refuse to replace an existing output folder unless asked to."""
    if path.exists() and not overwrite:
        raise InputError(f"{path}: already exists; pass --overwrite to replace it")
    if path.exists() and not path.is_dir():
        raise InputError(f"{path}: exists and is not a folder")
