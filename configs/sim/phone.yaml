# A phone as it comes: hand-held, the tablet IMU (48.53 Hz, Table 1 noise), mono
# 30 Hz with a rolling shutter (25 ms readout, stamped as Android does: the start of
# exposure of the first row), 8 ms exposure (motion blur), auto
# exposure, image stamps 15 ms late (td = -0.015 s, Kalibr's sign: t_imu = t_cam +
# td) and a written calibration 0.4 % off in its intrinsics (the extrinsics as
# rendered; `phone_uncalibrated` has them off too). simulation.yaml keeps the true
# values; mav0/cam0/photometric.csv the gain and offset of every frame.
duration_s: 20.0
imu:
  device: asus_tf201
camera:
  rate_hz: 30.0
  stereo: false
  effects:
    readout_s: 0.025
    stamp: first_row  # Android: the start of exposure of the first row
    exposure_s: 0.008
    blur_samples: 4
    td_s: -0.015
    auto_exposure:
      enabled: true
    intrinsics_error: 0.004
