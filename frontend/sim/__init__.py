"""Simulated sequences: smooth motion, exact IMU, ray-cast images of a textured room."""

from .simulate import SimulatorConfig, simulate, write_sequence

__all__ = ["SimulatorConfig", "simulate", "write_sequence"]
