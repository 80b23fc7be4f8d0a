"""`mobivio view RUN_DIR`: the run in the rerun viewer, or saved as an .rrd file."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_view(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view",
        help="a run in the rerun viewer (pip install 'mobivio[view]')",
        description="Trajectory with ground truth, landmarks, camera images with the"
        " feature tracks, the keyframes' 3-sigma position ellipsoids (runs made with"
        " --set smoother.covariance=true or run --view), playable over time. Opens the"
        " rerun viewer, or with --save writes an .rrd file (open it with"
        " `rerun FILE.rrd`).",
    )
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    p.add_argument("--save", type=Path, metavar="FILE.rrd", help="write, do not open")
    p.add_argument(
        "--sequence", type=Path, help="the run's sequence [from metrics.json]"
    )
    p.add_argument(
        "--image-step", type=int, default=1, metavar="N", help="every N-th image [1]"
    )
    p.add_argument("--overwrite", action="store_true", help="replace FILE.rrd")
    p.set_defaults(func=run_view)


def run_view(args: argparse.Namespace) -> int:
    from frontend.errors import InputError

    from ..evaluation.exports import read_run
    from ..viewer import ViewConfig, import_rerun, view_run
    from .common import claim_file

    import_rerun()  # fail before any work when the extra is missing
    if args.image_step < 1:
        raise InputError(f"--image-step {args.image_step}: must be >= 1")
    if args.save is not None:
        if args.save.suffix != ".rrd":
            raise InputError(f"--save {args.save}: the file name must end in .rrd")
        claim_file(args.save, args.overwrite, [args.run_dir, args.sequence])
    run = read_run(args.run_dir)
    info = view_run(
        run, args.save, args.sequence, ViewConfig(image_step=args.image_step)
    )
    where = args.save if args.save is not None else "the rerun viewer"
    print(
        f"{where}: {info['num_poses']} poses, {info['num_images']} images,"
        f" {info['num_ellipsoids']} covariance ellipsoids"
    )
    if not (args.run_dir / "keyframe_covariance.csv").exists():
        print(
            "  (no keyframe_covariance.csv: run with --view or"
            " --set smoother.covariance=true to record the ellipsoids)"
        )
    return 0
