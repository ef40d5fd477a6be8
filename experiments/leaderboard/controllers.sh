#!/usr/bin/env bash
# The leaderboard's controller rows: the cheap baselines, the paper's controllers and the real-time
# MPC (honest and privileged), then MBC and ANNC through the safety filter, on every task of both
# leaderboards, 5 evaluation episodes each (the
# seeds every learned family is evaluated on).  Resumable: a finished cell is kept.
#   bash experiments/leaderboard/controllers.sh          # then: python -m agents.evaluation.leaderboard
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PYTHON:-.venv/bin/python}
PAPER=(paper paper-noisy paper-mismatch paper-2x paper-4x paper-limited paper-saturated station-keeping)
LAB=(cybership-lab lab-figure-eight lab-fast lab-slow-line lab-strong-current lab-strong-waves lab-high-noise
     lab-damping-low lab-damping-high lab-initial-edge station-keeping-lab)
args() { for s in "$@"; do if [[ -n $s ]]; then printf -- '--scenario %s ' "$s"; fi; done; }
# shellcheck disable=SC2046
$PY -m agents.evaluation.benchmark --out results/leaderboard/controllers --agents --episodes 5 --resume \
  --baselines zero mbc-scaled mbc annc $(args "${PAPER[@]}" "${LAB[@]}")
# paper-saturated is certified infeasible: the MPC's rescues make its cells take about 20 min each
# shellcheck disable=SC2046
$PY -m agents.evaluation.benchmark --out results/leaderboard/mpc --agents --episodes 5 --resume \
  --baselines nmpc-rt nmpc-rt-oracle $(args "${PAPER[@]/paper-saturated}" "${LAB[@]}")
# MBC and ANNC through the honest predictive safety filter, beside their unfiltered rows
# shellcheck disable=SC2046
$PY -m agents.evaluation.benchmark --out results/leaderboard/filter --agents --episodes 5 --resume \
  --baselines mbc annc --filter only $(args "${PAPER[@]/paper-saturated}" "${LAB[@]}")
