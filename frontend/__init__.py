"""mobivio frontend: sensors -> measurements (datasets, cameras, IMU noise, tracks)."""

__version__ = "0.1.0"
