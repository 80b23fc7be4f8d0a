# Far scene: a drone cruising along a coastal cliff 80 m away at 30 m height, as in
# the GoPro clip of issue 40 (../shared/data/real/gopro_karma): forward speed 6 m/s
# swinging between 4.2 and 7.8 m/s, heading turns of +-20 deg, the gimbal keeping the
# camera level (pitch -5 deg, 0.1 deg residual jitter) with its yaw following the
# heading, looking sideways at the cliff. Scene: uniform water, a surf band whose foam
# moves, the cliff (80 m), hills 280 m away and a featureless sky. Camera: mono
# 320x240 at 30 Hz (63 deg wide), rolling shutter 20 ms stamped at the first row,
# 2 ms exposure (daylight), auto exposure, stamps 15 ms late, intrinsics 0.4 % off;
# IMU 200 Hz (ADIS16448 noise).
duration_s: 15.0
motion:
  source: outdoor
  outdoor:
    kind: drone_cruise
    distance_m: 80.0
    height_m: 30.0
    speed_m_s: 6.0
    speed_variation: 0.3
    speed_period_s: 8.0
    turn_deg: 20.0
    turn_period_s: 12.0
    pitch_deg: -5.0
    jitter_m: 0.05
    jitter_frequency_hz: [0.3, 1.5]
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
