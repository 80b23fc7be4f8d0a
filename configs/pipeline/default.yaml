# The pipeline as `mobivio run` uses it unless --config is given. Every key is
# optional: defaults live in the code (backend/config.py and the *Config classes).
frontend:
  stereo:
    keyframes_only: true     # the smoother only uses stereo at keyframes
smoother:
  mode: fixed_lag
  bias_model: random_walk
  substeps: 4
