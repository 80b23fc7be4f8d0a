# MAV-like motion from the real EuRoC V1_01 trajectory (ETH Vicon, 200 Hz, smoothed),
# IMU at 200 Hz with ADIS16448 noise, stereo 752x480 at 20 Hz with EuRoC's cam0/cam1
# intrinsics and extrinsics. The trajectory file lives in ../shared/data (not shipped).
duration_s: 60.0
motion:
  source: file
  trajectory_path: ../../../shared/data/groundtruth/euroc/V1_01_easy_original.txt
  start_s: 5.0
  smoothing_s: 0.1
imu:
  device: euroc_adis16448
camera:
  rate_hz: 20.0
  width: 752
  height: 480
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
  body_from_cam: [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
                  0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
                  -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
                  0.0, 0.0, 0.0, 1.0]
  stereo: true
  body_from_cam1: [0.0125552670891, -0.999755099723, 0.0182237714554, -0.0198435579556,
                   0.999598781151, 0.0130119051815, 0.0251588363115, 0.0453689425024,
                   -0.0253898008918, 0.0179005838253, 0.999517347078, 0.00786212447038,
                   0.0, 0.0, 0.0, 1.0]
