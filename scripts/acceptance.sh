#!/usr/bin/env bash
# The acceptance experiment of issue 6 (docs/results.md): generate the training data, train every
# model, evaluate with the oracle and with the 5-user population on every task and condition.
# Usage: bash scripts/acceptance.sh OUT_DIR [EPISODES_PER_CELL]   (default 20; OUT_DIR must not exist)
# Prints the wall time of every stage; results land in OUT_DIR/{oracle,population}/.
set -euo pipefail
if [[ $# -lt 1 ]]; then
    echo "usage: bash scripts/acceptance.sh OUT_DIR [EPISODES_PER_CELL]" >&2
    exit 2
fi
out="$1"
episodes="${2:-20}"
if [[ -e "$out" ]]; then
    echo "$out already exists: choose a new output folder" >&2
    exit 2
fi
cd "$(dirname "$0")/.."
export MUJOCO_GL="${MUJOCO_GL:-egl}" HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1
lilac=".venv/bin/lilac"
mkdir -p "$out"
start=$(date +%s)
stage() { echo "$1: $(( $(date +%s) - start )) s since start"; }

"$lilac" data generate --tasks all --demos-per-task 10 --out "$out/data" --workers 2
stage "generate"
for model in lilac lila nolang imitation; do
    "$lilac" train --model "$model" --data "$out/data" --out "$out/runs/$model" --quiet
done
stage "train"
for users in oracle population; do
    "$lilac" eval --runs "$out/runs" --tasks all --episodes "$episodes" --users "$users" --workers 2 --out "$out/$users"
    stage "eval $users"
done
