# The reference study's tablet (Aksoy & Alatan), measured at rest for 20 minutes.
# Table 1: per-sample standard deviations at 48.53 Hz; A = diag(accel sigma^2),
# Omega = diag(gyro sigma^2). The accelerometer stream of the study had gravity
# removed by Android; this file describes the raw sensor (gravity included) as the
# simulator and the smoother use it.
name: ASUS TF201 (Aksoy & Alatan)
rate_hz: 48.53
accelerometer:
  sigma_per_sample: [0.0254, 0.0311, 0.0238]   # m/s^2
  # The study shows drifting biases but gives no figure for them: the two values
  # below are typical of consumer MEMS accelerometers (assumed, not measured).
  random_walk: 1.0e-3          # m/s^3/sqrt(Hz)
  turn_on_bias_sigma: 0.05     # m/s^2
gyroscope:
  sigma_per_sample: [0.0011, 0.0008, 0.0007]   # rad/s
  random_walk: 5.0e-5          # rad/s^2/sqrt(Hz), assumed (consumer MEMS)
  turn_on_bias_sigma: 0.005    # rad/s, assumed
