#!/usr/bin/env bash
# The leaderboard's controller rows: the cheap baselines, the paper's controllers and the real-time
# MPC (honest and privileged), then MBC, ANNC and the shipped students through the safety filter,
# on the tasks of both leaderboards, 5 evaluation episodes each (the seeds every learned family is
# evaluated on).  Resumable: a finished cell is kept.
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
# Through the honest predictive safety filter, beside the unfiltered rows, on the tasks where the
# honest real-time MPC holds every episode (where a filter on its model can).  station-keeping is
# left out: with MBC's proposals the filter ran at about two steps per second there.  The shipped
# students have one training seed each: rows of their own, not a class's.
PAPER_HELD=(paper paper-2x paper-4x)
# shellcheck disable=SC2046
$PY -m agents.evaluation.benchmark --out results/leaderboard/filter-paper --episodes 5 --resume --filter only \
  --baselines mbc annc --agents agents/trained/dagger-rti-held-deep-paper $(args "${PAPER_HELD[@]}")
# On the lab ship the backup plan's last node is held deep inside the final band (--filter-lookahead
# inf, --filter-terminal-margin 0.4): without it the plans ride the shrinking band's edge into
# states no later plan can hold.
LAB_HELD=(cybership-lab lab-strong-waves lab-high-noise lab-damping-low lab-damping-high)
# shellcheck disable=SC2046
$PY -m agents.evaluation.benchmark --out results/leaderboard/filter --episodes 5 --resume --filter only \
  --filter-lookahead inf --filter-terminal-margin 0.4 --baselines mbc annc \
  --agents agents/trained/dagger-rti-held-tight-deep-lab agents/trained/lagppo-residual-student-lab \
  $(args "${LAB_HELD[@]}")
