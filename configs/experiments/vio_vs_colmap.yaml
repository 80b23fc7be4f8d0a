name: vio_vs_colmap
description: >
  VIO against the COLMAP baseline on the same images: accuracy (camera trajectories,
  SE(3) for VIO, Sim(3) for COLMAP), scale, run time. COLMAP uses every 2nd frame
  (sfm_config: any SfmConfig key).
sequences:
  - simulate: {preset: tablet, seed: 0, set: {duration_s: 20}}
  - simulate: {preset: tablet, seed: 3, set: {duration_s: 20}}
  - simulate: {preset: euroc, seed: 0, set: {duration_s: 30}}
sfm: true
sfm_config: {frame_step: 2}
metrics: [vio_vs_colmap.vio_ate_rmse_m, colmap.ate_rmse_m, vio_vs_colmap.vio_scale_error_percent,
          colmap.sim3_scale, colmap.registered_percent, timing.total_s, colmap.run_time_s, vio_vs_colmap.time_ratio]
plots:
  - {x: sequence, y: vio_vs_colmap.vio_ate_rmse_m}
  - {x: sequence, y: colmap.ate_rmse_m}
  - {x: sequence, y: vio_vs_colmap.time_ratio}
quick:
  sequences:
    - simulate: {preset: tablet, seed: 0, set: {duration_s: 3, camera.rate_hz: 15, motion.handheld.static_start_s: 0.5}}
