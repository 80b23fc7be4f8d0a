"""Readers and writers for sequences, trajectories and device noise files.

`load_sequence(path)` picks the reader from what the path holds (see `registry`).
The built-in readers register themselves when imported here.
"""

from . import bag_cache, euroc  # noqa: F401  (register the EuRoC/ASL and bag readers)
from .registry import is_sequence, load_sequence, register_reader
from .tum import read_tum, write_tum

__all__ = ["is_sequence", "load_sequence", "read_tum", "write_tum", "register_reader"]
