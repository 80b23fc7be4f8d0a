# Far scene: a hand-held phone carried along a quay at 1.4 m/s, looking across the
# river at a 12 m facade 40 m away (towers 240 m away behind it): step bob 3 cm at
# 2 Hz, sway, 0.5 deg hand shake, looking around +-15 deg every 10 s. The ground
# and water are uniform, the sky a gradient: every feature is 40-370 m away.
# Camera as in drone_cruise but the phone's shutter (25 ms readout); IMU: the
# tablet (48.53 Hz, Table 1 noise).
duration_s: 15.0
motion:
  source: outdoor
  outdoor:
    kind: walk
    distance_m: 40.0
    height_m: 1.6
    speed_m_s: 1.4
    jitter_m: 0.03
    jitter_frequency_hz: [1.0, 2.0]
    look_deg: 15.0
    look_period_s: 10.0
    pitch_deg: 8.0
    rotation_jitter_deg: 0.5
    rotation_jitter_hz: 3.0
    static_start_s: 0.5
    ramp_s: 1.5
imu:
  device: asus_tf201
scene:
  kind: coast
coast:
  cliff_height_m: 12.0
  surf_width_m: 0.0
  backdrop_height_m: 130.0
camera:
  rate_hz: 30.0
  width: 320
  height: 240
  intrinsics: [260.0, 260.0, 159.5, 119.5]
  distortion_coeffs: [-0.1, 0.02, 0.0, 0.0]
  stereo: false
  effects:
    readout_s: 0.025
    stamp: first_row
    exposure_s: 0.002
    blur_samples: 2
    td_s: -0.015
    auto_exposure:
      enabled: true
    intrinsics_error: 0.004
