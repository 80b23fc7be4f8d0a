name: window_length
description: >
  Does a short window pay off? ATE against the fixed-lag window for the reference
  tablet (IMU 48.53 Hz with its measured A and Omega, drifting bias), with the bias
  held constant in the window vs modelled as a random walk.
sequences:
  - simulate: {preset: tablet, seed: 0, set: {duration_s: 30}}
  - simulate: {preset: tablet, seed: 1, set: {duration_s: 30}}
base:
  noise: {device: asus_tf201}
grid:
  smoother.lag_s: [0.5, 1, 2, 5, 10, 20]
  smoother.bias_model: [constant, random_walk]
metrics: [ate.rmse_m, ate.rmse_percent_of_path, timing.real_time_factor, timing.update_ms_p95, num_recoveries]
plots:
  - {x: smoother.lag_s, y: ate.rmse_m, hue: smoother.bias_model}
  - {x: smoother.lag_s, y: timing.update_ms_p95, hue: smoother.bias_model}
quick:
  sequences:
    - simulate: {preset: tablet, seed: 0, set: {duration_s: 3, camera.rate_hz: 15, motion.handheld.static_start_s: 0.5}}
  grid:
    smoother.lag_s: [1, 3]
    smoother.bias_model: [random_walk]
