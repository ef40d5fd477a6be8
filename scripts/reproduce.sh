#!/usr/bin/env bash
# Set up (idempotent) and run the main job: the paper's Section 5 reproduced, into out/paper.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
python -m baselines.reproduce --out "${1:-out/paper}"
