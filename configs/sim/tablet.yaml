# Hand-held tablet in a room (the reference study's AR use case): mono camera at
# 30 Hz, IMU at 48.53 Hz with the ASUS TF201 noise of Table 1 (not aligned with frames).
duration_s: 20.0
imu:
  device: asus_tf201
camera:
  rate_hz: 30.0
  stereo: false
