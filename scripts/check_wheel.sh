#!/usr/bin/env bash
# Install mobivio as a user would and use it outside the source tree: build the wheel,
# install it (not editable) in a clean virtual environment, then from an empty folder
# simulate a 5 s tablet sequence, run the VIO on it from the CLI and from Python.
# The environment lives in .venv-wheel/ (git-ignored) and is recreated from scratch on
# each call; pip's cache makes the dependency install a matter of unpacking.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
PYTHON=${PYTHON:-python3}
work=$root/.venv-wheel
rm -rf "$work"
mkdir -p "$work"
echo "check_wheel: building the wheel"
"$PYTHON" -m pip wheel -q --no-deps -w "$work/dist" . >"$work/build.log" 2>&1 ||
  { tail -n 30 "$work/build.log" >&2; exit 1; }
wheel=$(ls "$work"/dist/mobivio-*.whl)
if ! unzip -l "$wheel" | grep -q 'mobivio_configs/sim/tablet.yaml'; then
  echo "check_wheel: $wheel does not ship the presets (mobivio_configs/)" >&2
  exit 1
fi
echo "check_wheel: installing $(basename "$wheel") into a clean venv"
"$PYTHON" -m venv "$work/venv"
"$work/venv/bin/python" -m pip install -q "$wheel" >"$work/install.log" 2>&1 ||
  { tail -n 30 "$work/install.log" >&2; exit 1; }
du -sm "$work/venv" | awk '{print "check_wheel: installed size " $1 " MB"}'
cd "$(mktemp -d)"
bin=$work/venv/bin
where=$("$bin/python" -c 'import backend; print(backend.__file__)')
case $where in
  "$work"/venv/*) ;;
  *) echo "check_wheel: backend imported from $where, not the wheel" >&2; exit 1 ;;
esac
"$bin/mobivio" simulate X --preset tablet --set duration_s=5
"$bin/mobivio" run X --out runs/X
"$bin/python" -c 'from backend import run_sequence; r = run_sequence("X"); print("python: ATE", r.metrics["ate"]["rmse_m"])'
echo "check_wheel: ok"
