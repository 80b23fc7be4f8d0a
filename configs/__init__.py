"""mobivio's shipped presets (installed as the package `mobivio_configs`)."""
