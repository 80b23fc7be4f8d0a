"""`mobivio imu consistency SEQUENCE`: NEES of preintegration windows against the
noise model, on a sequence with ground truth."""

from __future__ import annotations

import argparse
import dataclasses
import logging
import time
from pathlib import Path

from frontend.config import layered, to_dict
from frontend.datasets import load_sequence
from frontend.datasets.atomic import atomic_dir
from frontend.errors import InputError

from .common import check_output_dir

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
    c.add_argument("--config", type=Path, help="YAML of noise.* / consistency.* keys")
    c.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="e.g. --set noise.inflation=10 --set consistency.spacing_s=1 (repeatable)",
    )
    c.add_argument("--overwrite", action="store_true", help="replace the output folder")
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
    from ..config import PipelineConfig
    from ..evaluation.consistency import (
        ConsistencyRunConfig,
        recommended_inflation,
        usable_windows,
        window_nees,
        window_starts,
    )
    from ..evaluation.consistency_report import consistency_numbers, write_consistency
    from ..stages import resolve_noise
    from ..vio.noise_model import preintegration_params

    out_dir = args.out or Path(f"consistency_{args.sequence.resolve().name}")
    check_output_dir(out_dir, args.overwrite, [args.sequence, args.device, args.config])
    conf = layered(
        ConsistencyRunConfig,
        [args.config] if args.config else [],
        args.set,
        where="consistency config",
    )
    if args.device:
        conf = dataclasses.replace(
            conf, noise=dataclasses.replace(conf.noise, device=args.device)
        )
    if args.windows:
        conf = dataclasses.replace(
            conf,
            consistency=dataclasses.replace(
                conf.consistency, windows_s=_windows(args.windows)
            ),
        )
    start = time.perf_counter()
    seq = load_sequence(args.sequence)
    if seq.ground_truth is None:
        raise InputError(
            f"{args.sequence}: the sequence has no ground truth to test against"
        )
    noise = resolve_noise(PipelineConfig(noise=conf.noise), seq)
    params = preintegration_params(conf.noise, noise)
    c = conf.consistency
    lengths = usable_windows(seq.ground_truth, c)
    if lengths != tuple(sorted(c.windows_s)):
        left = sorted(set(c.windows_s) - set(lengths))
        logger.warning(
            "%s: windows of %s s leave fewer than 3 windows in the ground truth;"
            " left out",
            args.sequence,
            ", ".join(f"{x:g}" for x in left),
        )
        c = dataclasses.replace(c, windows_s=lengths)
        conf = dataclasses.replace(conf, consistency=c)
    starts = window_starts(seq.ground_truth, c)
    windows = [window_nees(c, params, seq, L, starts) for L in c.windows_s]
    recommended = recommended_inflation(windows, c.short_window_s, conf.noise.inflation)
    meta = {
        "sequence": seq.name,
        "device": noise.name,
        "inflation": conf.noise.inflation,
        "spacing_s": c.spacing_s,
        "substeps": c.substeps,
        "window_starts_s": [float(t) for t in starts],
        "config": to_dict(conf),
    }
    numbers = consistency_numbers(windows, c, recommended, meta)
    with atomic_dir(out_dir) as tmp:
        write_consistency(tmp, windows, numbers)
    verdicts = ", ".join(
        f"{w['window_s']:g} s {w['mean_nees_position']:.3g}"
        f" [{w['band_9973_mean_nees_position'][0]:.3g},"
        f" {w['band_9973_mean_nees_position'][1]:.3g}] {w['verdict_position']}"
        for w in numbers["windows"]
    )
    print(
        f"wrote {out_dir}: {len(starts)} windows per length; mean position NEES"
        f" [99.73 % band] {verdicts}; recommended inflation {recommended:.3g}"
        f" ({time.perf_counter() - start:.1f} s)"
    )
    return 0
