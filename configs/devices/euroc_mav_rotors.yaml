# EuRoC MAV IMU (ADIS16448) on the vehicle at rest with its rotors running: the
# reference study's procedure (per-sample sigma of a static recording, full
# covariance) on the first seconds of V1_01, before take-off (4.1 s, 821 samples):
#   F=../shared/data/euroc/V1_01_micro/mav0/imu0/data.csv
#   T0=$(awk -F, 'NR==2{print $1}' $F); mkdir -p rest/mav0/imu0
#   awk -F, -v a=$((T0+500000000)) -v b=$((T0+4600000000)) \
#     'NR==1 || ($1>=a && $1<=b)' $F > rest/mav0/imu0/data.csv
#   mobivio imu characterize rest/mav0/imu0/data.csv --set block_size=200
# Rotor vibration puts the white noise 8-20x above the datasheet's
# (euroc_adis16448.yaml). 4 s cannot show bias drift: the random walks and turn-on
# biases are the datasheet's. NEES on V1_01 in flight: docs/results.md
# (mobivio imu consistency ../shared/data/euroc/V1_01_micro --device euroc_mav_rotors).
name: EuRoC MAV, rotors running (measured at rest, V1_01)
rate_hz: 200
accelerometer:
  sigma_per_sample: [0.43362, 0.58914, 0.21737]   # m/s^2
  covariance_per_sample:                          # (m/s^2)^2
    - [0.188256, -0.004512, -0.061040]
    - [-0.004512, 0.347503, -0.035590]
    - [-0.061040, -0.035590, 0.047307]
  random_walk: 3.0e-3          # m/s^3/sqrt(Hz), datasheet (not measurable in 4 s)
  turn_on_bias_sigma: 0.1      # m/s^2, as euroc_adis16448.yaml
gyroscope:
  sigma_per_sample: [0.045815, 0.023527, 0.016922]  # rad/s
  covariance_per_sample:                            # (rad/s)^2
    - [2.10160e-3, 1.23469e-4, -2.41782e-4]
    - [1.23469e-4, 5.54173e-4, 2.0887e-6]
    - [-2.41782e-4, 2.0887e-6, 2.86718e-4]
  random_walk: 1.9393e-5       # rad/s^2/sqrt(Hz), datasheet
  turn_on_bias_sigma: 0.02     # rad/s, as euroc_adis16448.yaml
