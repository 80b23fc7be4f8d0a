#!/usr/bin/env bash
# The main job on embedded default data: simulate the `tablet` preset (hand-held
# tablet, IMU 48.53 Hz with the reference noise, mono 30 Hz) and load it back.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
OUT=${1:-out/tablet}
.venv/bin/mobivio simulate "$OUT/sequence" --preset tablet --overwrite
.venv/bin/mobivio info "$OUT/sequence"
