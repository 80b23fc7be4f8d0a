# Rotation-dominant, far: a phone panning +-50 deg (one sweep out and back every
# 12 s, +-5 deg of tilt) across a cliff 60 m away from the water's edge, turned by
# a person about a vertical axis 0.35 m behind the camera (0.3 m of translation per
# sweep), with 3 mm hand tremor and 0.3 deg shake. Surf, water and sky as in
# drone_cruise. Camera: the phone's (25 ms readout); IMU: the tablet.
duration_s: 15.0
motion:
  source: outdoor
  outdoor:
    kind: pan
    distance_m: 60.0
    height_m: 1.6
    look_deg: 50.0
    look_period_s: 12.0
    tilt_deg: 5.0
    pitch_deg: 12.0
    pivot_m: 0.35
    jitter_m: 0.003
    jitter_frequency_hz: [2.0, 6.0]
    rotation_jitter_deg: 0.3
    rotation_jitter_hz: 3.0
    static_start_s: 0.5
    ramp_s: 1.0
imu:
  device: asus_tf201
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
    readout_s: 0.025
    stamp: first_row
    exposure_s: 0.002
    blur_samples: 2
    td_s: -0.015
    auto_exposure:
      enabled: true
    intrinsics_error: 0.004
