# Datasheet-like values for a consumer tablet IMU (typical MEMS specifications:
# accelerometer 400 ug/sqrt(Hz), gyroscope 0.01 deg/s/sqrt(Hz), isotropic), as one
# would use without measuring the device. Compare with asus_tf201.yaml (measured).
name: tablet datasheet (typical MEMS)
rate_hz: 48.53
accelerometer:
  noise_density: 3.92e-3       # m/s^2/sqrt(Hz) = 400 ug/sqrt(Hz)
  random_walk: 1.0e-3
gyroscope:
  noise_density: 1.745e-4      # rad/s/sqrt(Hz) = 0.01 deg/s/sqrt(Hz)
  random_walk: 5.0e-5
