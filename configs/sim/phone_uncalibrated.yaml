# The `phone` preset with factory camera-IMU extrinsics as well: the written
# body_from_cam is also off, by 0.2 deg per axis in rotation and 2 mm per axis in
# translation (standard deviations), besides the intrinsics' 0.4 %. A rotation error
# of the camera against the IMU biases an online td estimate by about a millisecond
# (it changes the vision rotation in proportion to the angular rate, as a clock
# offset does), so run such a phone with `mobivio run SEQ --config phone`, which
# refines the calibration online (docs/results.md, "Phone-grade cameras").
# The same seed renders the same images as `phone`: only the written calibration
# differs.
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
    extrinsics_rotation_error_deg: 0.2
    extrinsics_translation_error_m: 0.002
