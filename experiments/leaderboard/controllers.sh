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
# MBC and ANNC through the honest predictive safety filter, beside their unfiltered rows, on the
# tasks where the honest real-time MPC holds every episode (where a filter on its model can), the
# lab ship's first (where the MPC itself leaves the bounds the filter's solves are slow: about one
# step per second on paper-noisy).
# station-keeping is left out: with MBC's proposals there the filter ran at about two steps per
# second (an episode of 4000 steps in half an hour).
HELD=(cybership-lab lab-strong-waves lab-high-noise lab-damping-low lab-damping-high paper paper-2x paper-4x)
# shellcheck disable=SC2046
$PY -m agents.evaluation.benchmark --out results/leaderboard/filter --agents --episodes 5 --resume \
  --baselines mbc annc --filter only $(args "${HELD[@]}")
# The shipped distilled students (and the residual around the lab one) through the filter, each at
# its own scale: one training seed each, so a row of their own, not a class's.
LAB_HELD=(cybership-lab lab-strong-waves lab-high-noise lab-damping-low lab-damping-high)
PAPER_HELD=(paper paper-2x paper-4x)
# shellcheck disable=SC2046
$PY -m agents.evaluation.benchmark --out results/leaderboard/filter --episodes 5 --resume --no-baselines --filter only \
  --agents agents/trained/dagger-rti-held-tight-deep-lab agents/trained/lagppo-residual-student-lab \
  $(args "${LAB_HELD[@]}")
# shellcheck disable=SC2046
$PY -m agents.evaluation.benchmark --out results/leaderboard/filter --episodes 5 --resume --no-baselines --filter only \
  --agents agents/trained/dagger-rti-held-deep-paper $(args "${PAPER_HELD[@]}")
