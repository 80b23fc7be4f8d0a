#!/usr/bin/env bash
# Set up, lint and type-check, run the test suite (extra arguments go to pytest),
# then install the wheel in a clean venv and use it from another folder.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
echo "test: ruff check, ruff format --check, mypy"
.venv/bin/ruff check .
.venv/bin/ruff format --check . >/dev/null
.venv/bin/mypy
# one worker per core; a file's tests stay on one worker (its fixtures are built once)
.venv/bin/python -m pytest -n auto --dist loadfile "$@"
echo "test: wheel install outside the source tree"
bash scripts/check_wheel.sh
