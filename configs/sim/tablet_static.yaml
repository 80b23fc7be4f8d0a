# The reference study's experiment: the tablet left still on a table for 20 minutes.
# IMU only (no images are rendered): 48.53 Hz, Table 1 white noise plus bias drift.
duration_s: 1200.0
motion:
  handheld:
    amplitude_m: [0.0, 0.0, 0.0]
    target_amplitude_m: [0.0, 0.0, 0.0]
    tremor_amplitude_m: 0.0
    roll_amplitude_deg: 0.0
imu:
  device: asus_tf201
camera:
  render: false
