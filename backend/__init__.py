"""mobivio backend: measurements -> trajectory (GTSAM), evaluation, baselines, CLI."""
