# The pipeline preset: `mobivio run`, `mobivio compare` and experiments start from it,
# then apply --config, an experiment's base and --set. Every key is optional: defaults
# live in the code (backend/config.py and the *Config classes).
frontend:
  detector:
    max_features: 180        # 250 (the frontend's default) costs ~25 % more time for no accuracy
  stereo:
    keyframes_only: true     # the smoother only uses stereo at keyframes
smoother:
  mode: fixed_lag
  bias_model: random_walk    # or constant: one bias per segment, shared across the window
  imu_factor: combined       # or imu: ImuFactor + bias between-factor (random_walk only)
  substeps: 4
