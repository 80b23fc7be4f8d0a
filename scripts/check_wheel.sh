#!/usr/bin/env bash
# Install mobivio as a user would and use it outside the source tree: build the wheel,
# install it (not editable) in a virtual environment of its own, then from an empty
# folder simulate a 5 s tablet sequence and run the VIO on it from the CLI and from
# Python. The environment (.venv-wheel/, git-ignored) is created from scratch, with the
# dependencies the wheel declares, whenever pyproject.toml changes; otherwise only the
# wheel is reinstalled (the dependency install is the slow part: ~1.4 GB).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
PYTHON=${PYTHON:-python3}
work=$root/.venv-wheel
start=$SECONDS
rm -rf "$work/dist"
mkdir -p "$work"
echo "check_wheel: building the wheel"
"$PYTHON" -m pip wheel -q --no-deps -w "$work/dist" . >"$work/build.log" 2>&1 ||
  { tail -n 30 "$work/build.log" >&2; exit 1; }
rm -rf build  # setuptools' in-tree build folder
wheel=$(ls "$work"/dist/mobivio-*.whl)
listing=$(unzip -l "$wheel")  # not piped into grep -q: its early exit fails pipefail
if ! grep -q 'mobivio_configs/sim/tablet.yaml' <<<"$listing"; then
  echo "check_wheel: $wheel does not ship the presets (mobivio_configs/)" >&2
  exit 1
fi
stamp=$work/venv/.pyproject-sha256
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
pip_install() {
  "$work/venv/bin/python" -m pip install -q --no-compile "$@" >"$work/install.log" 2>&1 ||
    { tail -n 30 "$work/install.log" >&2; exit 1; }
}
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  echo "check_wheel: reinstalling $(basename "$wheel") (dependencies unchanged)"
  pip_install --force-reinstall --no-deps "$wheel"
else
  echo "check_wheel: installing $(basename "$wheel") and its dependencies in a new venv"
  rm -rf "$work/venv"
  "$PYTHON" -m venv "$work/venv"
  pip_install "$wheel"
  echo "$want" >"$stamp"
fi
"$work/venv/bin/python" -m pip check >/dev/null
du -sm "$work/venv" | awk '{print "check_wheel: venv size " $1 " MB"}'
bin=$work/venv/bin
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cd "$tmp"
where=$("$bin/python" -c 'import backend; print(backend.__file__)')
case $where in
  "$work"/venv/*) ;;
  *) echo "check_wheel: backend imported from $where, not the wheel" >&2; exit 1 ;;
esac
"$bin/mobivio" simulate X --preset tablet --set duration_s=5 --set camera.rate_hz=15
"$bin/mobivio" run X
"$bin/python" -c 'from backend import run_sequence; print(run_sequence("X").metrics["ate"])'
echo "check_wheel: ok ($((SECONDS - start)) s)"
