"""`mobivio eval GT EST`: ATE and RPE of an estimate, computed with evo."""

from __future__ import annotations

import argparse
from pathlib import Path

from frontend.errors import InputError

from ..evaluation.metrics import Alignment
from .common import claim_file

DELTAS_M = (1.0, 2.0, 5.0, 10.0)


def add_eval(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "eval",
        help="ATE / RPE of an estimate against ground truth (evo)",
        description="Inputs: TUM or KITTI files, EuRoC CSV (told by content), sequence"
        " folders, "
        "run folders (trajectory.txt) and SfM folders (camera_trajectory.txt)."
        " Numbers are "
        "those of evo_ape / evo_rpe with the same options.",
    )
    p.add_argument("gt", type=Path, metavar="GT", help="reference trajectory")
    p.add_argument("est", type=Path, metavar="EST", help="estimated trajectory")
    p.add_argument(
        "--align",
        choices=[a.value for a in Alignment],
        default="se3",
        help="se3 (VIO), sim3 (scale-free SfM), posyaw (4-DoF), none [se3]",
    )
    p.add_argument(
        "--max-diff",
        type=float,
        default=0.01,
        help="association tolerance, seconds [0.01]",
    )
    p.add_argument(
        "--delta",
        type=float,
        nargs="*",
        default=list(DELTAS_M),
        metavar="M",
        help="RPE segment lengths in metres [1 2 5 10]",
    )
    p.add_argument(
        "--interpolate-gt",
        action="store_true",
        help="interpolate GT at the estimate's times instead of nearest stamps"
        " (what a run's metrics.json does)",
    )
    p.add_argument("--json", type=Path, help="also write the numbers to this JSON file")
    p.set_defaults(func=run_eval)


def _check_numbers(args: argparse.Namespace) -> None:
    if not args.max_diff >= 0:  # also NaN
        raise InputError(f"--max-diff {args.max_diff:g}: must be >= 0 seconds")
    for d in args.delta:
        if not (d > 0 and d < float("inf")):
            raise InputError(f"--delta {d:g}: segment lengths must be > 0 metres")


def _row(name: str, stats: dict[str, float], keys: tuple[str, ...]) -> str:
    return f"{name:22}" + "".join(f" {stats[k]:11.6g}" for k in keys)


def run_eval(args: argparse.Namespace) -> int:
    from ..stages import evaluate_trajectories

    _check_numbers(args)
    if args.json is not None:  # an earlier result may be replaced, an input not
        claim_file(args.json, True, [args.gt, args.est])
    evaluation = evaluate_trajectories(
        args.gt, args.est, args.align, args.max_diff, args.interpolate_gt, args.delta
    )
    align, a, rpe_m = evaluation.alignment, evaluation.ate, evaluation.rpe_m
    print(
        f"{args.est} vs {args.gt}: {a.num_pairs} pairs, alignment {align.value}"
        + (f", scale {a.scale:.6f}" if align is Alignment.SIM3 else "")
    )
    keys = ("rmse", "mean", "median", "std", "min", "max", "sse")
    print(f"{'metric':22}" + "".join(f" {k:>11}" for k in keys))
    print(_row("ATE translation (m)", a.trans_stats, keys))
    print(_row("ATE rotation (deg)", a.rot_stats, keys))
    for name, stats in rpe_m.items():
        if stats is not None:
            print(_row(f"RPE {name} (m)", stats, keys))
    short = [name for name, stats in rpe_m.items() if stats is None]
    if short:
        print(
            f"RPE {', '.join(short)}: left out, no pair of poses that far apart along"
            " the path (set the segment lengths with --delta)"
        )
    if args.json:
        try:
            evaluation.write_json(args.json)
        except OSError as exc:
            raise InputError(
                f"--json {args.json}: cannot write it ({exc.strerror or exc})"
            ) from None
    return 0
