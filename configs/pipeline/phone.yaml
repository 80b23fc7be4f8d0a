# A phone or tablet as it comes: a calibration from the maker or a quick
# calibration app, a clock not shared between camera and IMU, auto exposure.
#   mobivio run SEQ --config phone
# Over the defaults (which already estimate td, correct a stated rolling-shutter
# readout and compensate auto exposure) this refines cam0's extrinsics and
# intrinsics online (backend/vio/calibration.py). On the `phone_uncalibrated`
# simulator preset (extrinsics 0.16-0.70 deg off; 20 s, 5 seeds) it took the ATE
# from 0.79-1.48 cm to 0.52-0.80 cm and td to within 0.28-0.70 ms of the truth
# from 5 s on, where the defaults missed 1 ms; on `phone` (only the intrinsics
# off) the ATE from 0.47-1.09 to 0.40-0.69 cm (docs/results.md, "Phone-grade
# cameras"). Do not use it with a good calibration: there it costs accuracy
# (stereo euroc20_s1 0.22 -> 0.57 cm) and 15-45 % more smoother time (2x on
# that stereo sequence).
calibration:
  refine: all
