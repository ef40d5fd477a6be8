#!/usr/bin/env bash
# Set up (idempotent) and run the whole test suite: lint, then pytest with doctests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
ruff check usv_gym baselines agents tests
python -m pytest --doctest-modules usv_gym baselines agents tests "$@"
