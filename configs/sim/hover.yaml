# Rotation-dominant, far: a drone hovering 80 m from the cliff at 30 m height, its
# position drifting by about 10 cm (0.2-1 Hz), yawing slowly (+-20 deg over 30 s,
# at most 4 deg/s), the gimbal level with 0.1 deg residual jitter. Scene, camera
# and IMU as in drone_cruise.
duration_s: 15.0
motion:
  source: outdoor
  outdoor:
    kind: hover
    distance_m: 80.0
    height_m: 30.0
    look_deg: 20.0
    look_period_s: 30.0
    pitch_deg: -5.0
    jitter_m: 0.1
    jitter_frequency_hz: [0.2, 1.0]
    rotation_jitter_deg: 0.1
    static_start_s: 0.5
    ramp_s: 2.0
imu:
  device: euroc_adis16448
scene:
  kind: coast
camera:
  rate_hz: 30.0
  width: 320
  height: 240
  intrinsics: [260.0, 260.0, 159.5, 119.5]
  distortion_coeffs: [-0.1, 0.02, 0.0, 0.0]
  stereo: false
  effects:
    readout_s: 0.02
    stamp: first_row
    exposure_s: 0.002
    blur_samples: 2
    td_s: -0.015
    auto_exposure:
      enabled: true
    intrinsics_error: 0.004
