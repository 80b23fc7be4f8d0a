"""One module per `mobivio` subcommand: parse arguments, call the stages, write
outputs."""

from .calibrate import add_calibrate
from .compare import add_compare
from .eval import add_eval
from .experiment import add_experiment
from .export import add_export, add_export_noise
from .import_ import add_import
from .imu import add_imu
from .info import add_info
from .run import add_run
from .sfm import add_sfm
from .simulate import add_simulate
from .track import add_track
from .view import add_view

__all__ = [
    "add_calibrate",
    "add_compare",
    "add_eval",
    "add_experiment",
    "add_export",
    "add_export_noise",
    "add_imu",
    "add_import",
    "add_info",
    "add_run",
    "add_sfm",
    "add_simulate",
    "add_track",
    "add_view",
]
