"""`mobivio imu consistency SEQUENCE`: NEES of preintegration windows against the
noise model, on a sequence with ground truth."""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from frontend.errors import InputError

from .common import add_config_options, check_output_dir

logger = logging.getLogger(__name__)


def add_consistency(imu_sub: argparse._SubParsersAction) -> None:
    c = imu_sub.add_parser(
        "consistency",
        help="NEES of preintegration windows vs the noise model (needs ground truth)",
        description="Preintegrates windows of a sequence from its ground-truth states"
        " with the ground-truth biases and compares the error with the preintegration"
        " covariance (NEES, chi^2 at 99.73 %). Per window length the mean NEES is"
        " consistent inside the 99.73 % band of the mean of its independent"
        " (non-overlapping) windows, overconfident above, underconfident below:"
        " consistency.json, report.md, figures/consistency.png.",
    )
    c.add_argument("sequence", type=Path, metavar="SEQUENCE", help="EuRoC ASL folder")
    c.add_argument(
        "--device",
        metavar="NAME|FILE",
        help="device noise file [the sequence's imu0/sensor.yaml]",
    )
    c.add_argument(
        "--windows",
        metavar="S,S,...",
        help="window lengths in seconds [0.25,0.5,1,2,5]",
    )
    c.add_argument("--out", type=Path, help="output folder [consistency_<SEQUENCE>]")
    add_config_options(
        c,
        "noise.* / consistency.*",
        overwrite_help="replace the output folder",
        set_help="e.g. --set noise.inflation=10 --set consistency.spacing_s=1"
        " (repeatable)",
    )
    c.set_defaults(func=run_consistency)


def _windows(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise InputError(
            f"--windows {text!r}: expected seconds separated by commas, e.g. 0.5,1,2"
        ) from None
    if not values or not all(0 < v < float("inf") for v in values):
        raise InputError(
            f"--windows {text!r}: window lengths must be finite and > 0 seconds"
        )
    return tuple(sorted(values))


def run_consistency(args: argparse.Namespace) -> int:
    from ..stages import imu_consistency

    out_dir = args.out or Path(f"consistency_{args.sequence.resolve().name}")
    check_output_dir(out_dir, args.overwrite, [args.sequence, args.device, args.config])
    start = time.perf_counter()
    windows_s = _windows(args.windows) if args.windows else None
    result = imu_consistency(
        args.sequence, args.config, args.set, args.device, windows_s
    )
    result.write(out_dir)
    numbers = result.numbers
    verdicts = ", ".join(
        f"{w['window_s']:g} s {w['mean_nees_position']:.3g}"
        f" [{w['band_9973_mean_nees_position'][0]:.3g},"
        f" {w['band_9973_mean_nees_position'][1]:.3g}] {w['verdict_position']}"
        for w in numbers["windows"]
    )
    print(
        f"wrote {out_dir}: {len(result.starts)} windows per length; mean position NEES"
        f" [99.73 % band] {verdicts}; recommended inflation"
        f" {result.recommended_inflation:.3g} ({time.perf_counter() - start:.1f} s)"
    )
    return 0
