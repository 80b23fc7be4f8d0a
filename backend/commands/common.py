"""Helpers shared by subcommands: the common options and output folders."""

from __future__ import annotations

import argparse
import tempfile
from collections.abc import Iterable
from pathlib import Path

from frontend.datasets.atomic import OutputClaim, check_file_not_input, claim_output
from frontend.errors import InputError


def add_config_options(
    parser: argparse.ArgumentParser,
    what: str,
    example: str = "",
    overwrite_help: str | None = "replace the output folder if it exists",
    *,
    config_help: str | None = None,
    set_help: str | None = None,
) -> None:
    """The options every configurable subcommand shares: --config, --set and (unless
    `overwrite_help` is None, when the command places it itself) --overwrite.
    `config_help`/`set_help` replace the help built from `what`/`example`."""
    parser.add_argument(
        "--config", type=Path, help=config_help or f"YAML of {what} keys"
    )
    add_set_option(
        parser,
        "--set",
        set_help or f"override one key, e.g. --set {example} (repeatable)",
    )
    if overwrite_help is not None:
        parser.add_argument("--overwrite", action="store_true", help=overwrite_help)


def add_set_option(parser: argparse.ArgumentParser, flag: str, help: str) -> None:
    """A repeated `KEY=VALUE` override option (`--set`, `--sfm-set`)."""
    parser.add_argument(
        flag, action="append", default=[], metavar="KEY=VALUE", help=help
    )


def config_file(args: argparse.Namespace) -> Path | None:
    """The --config file, if given."""
    return getattr(args, "config", None)


def check_output_dir(
    path: Path, overwrite: bool, inputs: Iterable[Path | None] = ()
) -> OutputClaim:
    """Claim an output folder for this command: refuse to replace an existing one
    unless asked to, or one that is or holds an input (`inputs`: the command's input
    files and folders), and fail if another mobivio process is writing it (the claim
    is released when the command ends, see `backend.cli.main`)."""
    return claim_output(path, overwrite, inputs)


def claim_file(path: Path, overwrite: bool, inputs: Iterable[Path | None] = ()) -> Path:
    """Refuse to replace a file unless asked, to write onto a folder, onto an input
    or a run folder's own file (`inputs`), or where files cannot be made (tried with
    a temporary file beside it)."""
    from ..evaluation.exports import RUN_FILES

    check_file_not_input(path, inputs, RUN_FILES)
    if path.is_dir():
        raise InputError(f"{path}: is a folder; give the file to write")
    if path.exists() and not overwrite:
        raise InputError(f"{path}: already exists; pass --overwrite to replace it")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=f".{path.name}."):
            pass
    except OSError as exc:
        raise InputError(
            f"{path}: cannot write there ({exc.strerror or exc}); choose another path"
        ) from None
    return path
