"""`mobivio run SEQUENCE`: VIO on one sequence (or several) -> run folder(s)."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from .common import add_config_options, check_output_dir

logger = logging.getLogger("mobivio")


def add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="VIO on a sequence (or several) -> run folder",
        description="Frontend, initialization and the GTSAM fixed-lag smoother on"
        " EuRoC ASL "
        "folders; writes trajectory.txt (TUM), states.csv, landmarks.ply,"
        " metrics.json, "
        "report.md and figures/ per sequence.",
    )
    p.add_argument(
        "sequences",
        type=Path,
        nargs="+",
        metavar="SEQUENCE",
        help="sequence folder(s) (EuRoC ASL, TUM-VI) or ROS bag(s) with Kalibr files",
    )
    add_config_options(
        p,
        "PipelineConfig",
        overwrite_help=None,
        config_help="pipeline YAML applied over the defaults (PipelineConfig), or a"
        " shipped one by name: phone (refines a phone's calibration online)",
        set_help="override, e.g. --set smoother.lag_s=3 --set noise.device=asus_tf201",
    )
    p.add_argument(
        "--out",
        type=Path,
        help="run folder (one sequence) or parent folder (several) [runs/]",
    )
    p.add_argument(
        "--overwrite", action="store_true", help="replace existing run folders"
    )
    p.add_argument(
        "--view",
        action="store_true",
        help="open each run in the rerun viewer (pip install 'mobivio[view]'); turns"
        " on smoother.covariance for its ellipsoids",
    )
    p.set_defaults(func=run_run)


def run_run(args: argparse.Namespace) -> int:
    from frontend.process import warm_up

    warm_up()  # the frontend's fork server imports beside the backend's imports
    from frontend.datasets import load_sequence
    from frontend.errors import InputError

    from ..stages import check_runnable, pipeline_config, resolve_noise, run_sequence

    if args.view:  # fail before the runs when the extra is missing
        from ..viewer import import_rerun

        import_rerun()
    # the viewer draws the keyframe covariances: on over the config, under --set
    sets = ["smoother.covariance=true", *args.set] if args.view else args.set
    conf = pipeline_config(args.config, sets)
    many = len(args.sequences) > 1
    base = args.out or Path("runs")
    outs = [base / s.name if many or args.out is None else base for s in args.sequences]
    if len(set(outs)) < len(outs):
        raise InputError(
            "two SEQUENCE folders have the same name and would share a run folder;"
            " run them separately with --out"
        )
    inputs = [*args.sequences, args.config]
    claims = [check_output_dir(out, args.overwrite, inputs) for out in outs]
    seqs = []  # every sequence is loaded and checked before the first run starts
    for seq_dir in args.sequences:
        seq = load_sequence(seq_dir)
        check_runnable(seq)
        resolve_noise(conf, seq)
        seqs.append(seq)
    for seq, out, claim in zip(seqs, outs, claims, strict=True):
        run = run_sequence(seq, conf, work_dir=claim.work_dir)
        run.write(out)
        m = run.metrics
        ate_text = ""
        a = m.ate
        if a is not None and a.rmse_m is not None:
            pct = a.rmse_percent_of_path
            ate_text = (
                f", ATE {a.rmse_m * 100:.2f} cm "
                f"({pct or 0.0:.2f} % of {a.path_length_m:.1f} m)"
            )
        elif a is not None:
            ate_text = f", ATE undefined ({a.undefined_reason})"
        print(
            f"wrote {out}: {m.num_keyframes} keyframes, init"
            f" {m.init_method}{ate_text}, "
            f"real-time factor {m.timing.real_time_factor:.2f}, recoveries"
            f" {m.num_recoveries}"
        )
        if args.view:
            from ..evaluation.exports import read_run
            from ..viewer import view_run

            view_run(read_run(out))
    return 0
