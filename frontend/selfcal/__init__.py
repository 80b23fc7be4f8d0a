"""Target-free camera-IMU calibration: image rotations against the gyro."""

from .calibrate import SelfCalConfig, SelfCalResult, calibrate

__all__ = ["SelfCalConfig", "SelfCalResult", "calibrate"]
