#!/usr/bin/env bash
# The acceptance experiment of the control-space issue (docs/results.md): the default data pipeline
# (scripted demonstrations, then rounds of data aggregation rolling out LILA), every model trained
# on the same data, evaluated with the oracle and the 5-user population in the nominal, shifted and
# ambiguous conditions; then the paper's own setting, `fixed` (one layout for demonstrations and
# evaluation), for LILAC, LILA and end-effector control.
# Usage: bash scripts/acceptance.sh OUT_DIR [EPISODES_PER_CELL] [--vocab FILE]
#        (default 20 episodes; OUT_DIR must not exist; --vocab goes to every lilac eval)
# Results: OUT_DIR/{oracle,population}/results.json and OUT_DIR/fixed/{oracle,population}/results.json.
set -euo pipefail
usage="usage: bash scripts/acceptance.sh OUT_DIR [EPISODES_PER_CELL] [--vocab FILE]"
out="" episodes=20 vocab=()
while [[ $# -gt 0 ]]; do
    case "$1" in
        --vocab) [[ $# -ge 2 ]] || { echo "$usage" >&2; exit 2; }; vocab=(--vocab "$(realpath "$2")"); shift 2 ;;
        -*) echo "$usage" >&2; exit 2 ;;
        *) if [[ -z "$out" ]]; then out="$1"; else episodes="$1"; fi; shift ;;
    esac
done
if [[ -z "$out" ]]; then echo "$usage" >&2; exit 2; fi
if [[ -e "$out" ]]; then echo "$out already exists: choose a new output folder" >&2; exit 2; fi
if ! [[ "$episodes" =~ ^[1-9][0-9]*$ ]]; then echo "EPISODES_PER_CELL must be a positive whole number, got $episodes" >&2; exit 2; fi
cd "$(dirname "$0")/.."
export MUJOCO_GL="${MUJOCO_GL:-egl}" HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1
lilac=".venv/bin/lilac"
rounds=3 rollouts=10
mkdir -p "$out"
start=$(date +%s)
stage() { echo "$1: $(( $(date +%s) - start )) s since start"; }

# Each training runs on one thread (lilac train --threads 1, deterministic), so the models train side by side,
# one per CPU: the same runs, byte for byte, in less time.
train_models() {  # train_models DATA RUNS_DIR MODEL...
    local data="$1" runs="$2"; shift 2
    local cpus pids=()
    cpus=$(nproc)
    for model in "$@"; do
        "$lilac" train --model "$model" --data "$data" --out "$runs/$model" --quiet > /dev/null &
        pids+=($!)
        if (( ${#pids[@]} >= cpus )); then wait "${pids[0]}"; pids=("${pids[@]:1}"); fi
    done
    for pid in "${pids[@]}"; do wait "$pid"; done
}

# data -> LILA -> aggregation rounds -> the same aggregated data for every model
pipeline() {  # pipeline CONDITION DIR MODEL...
    local condition="$1" dir="$2"; shift 2
    "$lilac" data generate --tasks all --demos-per-task 10 --condition "$condition" --out "$dir/demos" --workers 2
    "$lilac" train --model lila --data "$dir/demos" --out "$dir/demo-runs/lila" --quiet > /dev/null
    "$lilac" data aggregate --data "$dir/demos" --run "$dir/demo-runs/lila" --condition "$condition" --rounds "$rounds" \
        --rollouts "$rollouts" --users oracle,population --workers 2 --out "$dir/data"
    train_models "$dir/data" "$dir/runs" "$@"
}

pipeline nominal "$out" lilac lila nolang imitation
stage "data, aggregation and training (nominal)"
for users in oracle population; do
    "$lilac" eval --runs "$out/runs" --tasks all --episodes "$episodes" --users "$users" --workers 2 "${vocab[@]}" --out "$out/$users"
    stage "eval $users"
done
pipeline fixed "$out/fixed" lilac lila
stage "data, aggregation and training (fixed)"
for users in oracle population; do
    "$lilac" eval --runs "$out/fixed/runs" --methods lilac,lila,endeff --tasks all --condition fixed --episodes "$episodes" \
        --users "$users" --workers 2 "${vocab[@]}" --out "$out/fixed/$users"
    stage "eval fixed $users"
done
