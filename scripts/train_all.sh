#!/usr/bin/env bash
# Retrain the shipped agents the way they were made: the sweep of experiments/sweeps/main.yml (every
# family, 5 training seeds, evaluated on its scenarios and its generalisation suite, as Ray tasks
# on this machine), then each finished family's median seed copied into agents/trained/<family>/,
# then the benchmark of those agents beside MBC and ANNC.
#
#   bash scripts/train_all.sh [SWEEP_DIR] [BENCH_DIR]
#
# The whole sweep is many hours of CPU (each run is 5-30 minutes of one core); it is resumable:
# the same command, stopped at any point, continues where it was. To start from the runs that are
# committed instead of retraining them, copy them first:
#   cp -r results/sweep-main runs/sweep-main
# WORKERS (default: the number of CPUs) caps the runs trained at once.
set -euo pipefail
cd "$(dirname "$0")/.."
. .venv/bin/activate
SWEEP=${1:-runs/sweep-main}
BENCH=${2:-out/benchmark}
WORKERS=${WORKERS:-$(nproc)}

python -m agents.lab.sweep experiments/sweeps/main.yml --out "$SWEEP" --workers "$WORKERS"
python -m agents.lab.sweep experiments/sweeps/main.yml --out "$SWEEP" --ship agents/trained
du -sh agents/trained
python -m agents.evaluation.benchmark --out "$BENCH" --episodes 5 --baselines mbc annc
