#!/usr/bin/env bash
# Runs the whole test suite on all cores. Usage: bash scripts/test.sh [pytest args]
set -uo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL="${MUJOCO_GL:-egl}" HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1
.venv/bin/python -m pytest -n 2 --dist loadgroup "$@"
rc=$?
# pytest's 5 means "no tests collected": that is a failure for us, not a pass.
exit $rc
