#!/usr/bin/env bash
# Runs the whole test suite on all cores. Usage: bash scripts/test.sh [pytest args]
set -uo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL="${MUJOCO_GL:-egl}" HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1
# Lint and types first (seconds): a new violation fails the run before the tests start.
# (Only for the whole suite: with arguments, e.g. one test file, they are left to the caller.)
if [ $# -eq 0 ]; then
  .venv/bin/ruff check lilac_robot tests scripts || { echo "ruff check failed (config in pyproject.toml)"; exit 1; }
  .venv/bin/ruff format --check lilac_robot tests scripts || { echo "ruff format: run .venv/bin/ruff format lilac_robot tests scripts"; exit 1; }
  .venv/bin/mypy || { echo "mypy failed (config in pyproject.toml)"; exit 1; }
fi
.venv/bin/python -m pytest -n 2 --dist loadgroup "$@"
rc=$?
# pytest's 5 means "no tests collected": that is a failure for us, not a pass.
exit $rc
