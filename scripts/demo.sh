#!/usr/bin/env bash
# The main job on embedded default data: simulate the `tablet` preset (hand-held
# tablet, IMU 48.53 Hz with the reference noise, mono 30 Hz, 20 s), run the VIO, run
# the COLMAP baseline on the same images, and write the comparison report.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
OUT=${1:-out/tablet}
.venv/bin/mobivio simulate "$OUT/sequence" --preset tablet --overwrite
.venv/bin/mobivio info "$OUT/sequence"
# COLMAP on every 3rd frame (10 Hz) keeps the baseline to a few minutes on 2 cores
.venv/bin/mobivio compare "$OUT/sequence" --out "$OUT/compare" --overwrite --sfm-set frame_step=3
echo "report: $OUT/compare/report/report.md (VIO run: $OUT/compare/run/report.md)"
