"""Readers and writers for sequences, trajectories and device noise files."""

from .euroc import load_sequence
from .tum import read_tum, write_tum

__all__ = ["load_sequence", "read_tum", "write_tum"]
