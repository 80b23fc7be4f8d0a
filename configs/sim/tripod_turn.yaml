# Rotation-dominant, far: a phone on a tripod turned about its camera centre (no
# translation of the camera at all; the IMU, 5 cm away, moves on a small circle):
# out to 70 deg and back every 10 s with 5 deg of tilt, facing a cliff 60 m away.
# Camera: the phone's (25 ms readout); IMU: the tablet.
duration_s: 15.0
motion:
  source: outdoor
  outdoor:
    kind: tripod_turn
    distance_m: 60.0
    height_m: 1.5
    look_deg: 70.0
    look_period_s: 10.0
    tilt_deg: 5.0
    pitch_deg: 12.0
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
