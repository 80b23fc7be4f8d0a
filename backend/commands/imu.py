"""`mobivio imu characterize LOG`: static-recording noise analysis."""

from __future__ import annotations

import argparse

from frontend.errors import InputError


def add_imu(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("imu", help="IMU tools (characterize a static recording)")
    imu_sub = p.add_subparsers(dest="imu_command", metavar="IMU_COMMAND", required=True)
    c = imu_sub.add_parser(
        "characterize",
        help="static log -> device YAML, report, figures (not implemented yet)",
    )
    c.add_argument("log", help="static IMU recording")
    c.set_defaults(func=run_characterize)


def run_characterize(args: argparse.Namespace) -> int:
    raise InputError(
        "'mobivio imu characterize' is not implemented yet (planned in issue #3)"
    )
