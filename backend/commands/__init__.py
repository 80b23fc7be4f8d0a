"""One module per `mobivio` subcommand: parse arguments, call the stages, write outputs."""

from .eval import add_eval
from .imu import add_imu
from .info import add_info
from .run import add_run
from .simulate import add_simulate
from .track import add_track

__all__ = ["add_eval", "add_imu", "add_info", "add_run", "add_simulate", "add_track"]
