name: noise_model
description: >
  How much does the measured noise model matter? The tablet sequence estimated with
  the measured A and Omega, with datasheet-like values, and with both inflated x3, x10
  (and deflated x0.3, too confident).
sequences:
  - simulate: {preset: tablet, seed: 0, set: {duration_s: 30}}
  - simulate: {preset: tablet, seed: 2, set: {duration_s: 30}}
grid:
  noise.device: [asus_tf201, tablet_datasheet]
  noise.inflation: [0.3, 1, 3, 10]
metrics: [ate.rmse_m, ate.rmse_percent_of_path, num_recoveries]
plots:
  - {x: noise.inflation, y: ate.rmse_m, hue: noise.device}
quick:
  sequences:
    - simulate: {preset: tablet, seed: 0, set: {duration_s: 3, camera.rate_hz: 15, motion.handheld.static_start_s: 0.5}}
  grid:
    noise.device: [asus_tf201]
    noise.inflation: [1, 10]
