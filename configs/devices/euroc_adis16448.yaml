# EuRoC MAV dataset IMU (ADIS16448), published Kalibr values from mav0/imu0/sensor.yaml.
name: ADIS16448 (EuRoC)
rate_hz: 200
accelerometer:
  noise_density: 2.0e-3        # m/s^2/sqrt(Hz)
  random_walk: 3.0e-3          # m/s^3/sqrt(Hz)
  turn_on_bias_sigma: 0.1      # m/s^2 (simulation only; EuRoC biases are ~0.1)
gyroscope:
  noise_density: 1.6968e-4     # rad/s/sqrt(Hz)
  random_walk: 1.9393e-5       # rad/s^2/sqrt(Hz)
  turn_on_bias_sigma: 0.02     # rad/s (simulation only; EuRoC biases are ~0.02-0.08)
