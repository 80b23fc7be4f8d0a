"""mobivio: visual-inertial odometry toolkit (simulate, characterize IMUs, run,
compare).

Each subcommand prints one line and exits with code 2 on bad input.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import signal
import sys
import threading
from typing import Any

from frontend import __version__
from frontend.errors import InputError

logger = logging.getLogger("mobivio")

FORKS_FRONTEND = ("run", "compare", "experiment")
"""Commands whose first work is a VIO run: the frontend's fork server is started
before the command modules are even imported, so that its own imports (OpenCV,
scipy, the frontend; ~0.5 s) run beside this process's instead of ahead of the
first frame (which came 0.49-0.57 s into a run when the server started from the
command; timed to the first frame, docs/results.md, "Speed", and
docs/log/2026-12-24-speed-sessions-7-21.md)."""


def build_parser() -> argparse.ArgumentParser:
    from . import commands

    parser = argparse.ArgumentParser(prog="mobivio", description=__doc__)
    parser.add_argument("--version", action="version", version=f"mobivio {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    commands.add_simulate(sub)
    commands.add_info(sub)
    commands.add_import(sub)
    commands.add_imu(sub)
    commands.add_track(sub)
    commands.add_run(sub)
    commands.add_calibrate(sub)
    commands.add_eval(sub)
    commands.add_sfm(sub)
    commands.add_compare(sub)
    commands.add_experiment(sub)
    commands.add_export(sub)
    commands.add_export_noise(sub)
    commands.add_view(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    words = [a for a in (sys.argv[1:] if argv is None else argv) if a[:1] != "-"]
    if words[:1] and words[0] in FORKS_FRONTEND:
        from frontend.process import warm_up

        with contextlib.suppress(OSError):  # the frontend's own start reports it
            warm_up()
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    name = " ".join(
        n for n in ("mobivio", args.command, getattr(args, "imu_command", None)) if n
    )
    previous = _terminate_cleanly()
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the environment: permissions, a full disk, ...
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"{name}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    except MemoryError:
        print(f"{name}: error: out of memory", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return 130
    finally:
        from frontend.datasets.atomic import release_all

        release_all()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _on_sigterm(signum: int, frame: object) -> None:
    raise KeyboardInterrupt  # unwinds: temporaries removed, children stopped


def _terminate_cleanly() -> Any:
    """SIGTERM unwinds like Ctrl-C (Python's default would skip all clean-up)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _on_sigterm)


if __name__ == "__main__":
    sys.exit(main())
