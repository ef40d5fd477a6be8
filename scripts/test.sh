#!/usr/bin/env bash
# Set up (idempotent) and run the whole test suite: lint, format, the import layers, then pytest
# with doctests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
ruff check usv_gym baselines agents tests benchmarks
ruff format --check usv_gym baselines agents tests benchmarks
mypy  # usv_gym and baselines ([tool.mypy] in pyproject.toml)
lint-imports  # the layers of pyproject.toml: agents > baselines > usv_gym, and agents/ by life cycle
# Both cores (pytest-xdist; a test file stays on one worker, so its fixtures are built once there):
# the suite took 661 s on one core and 347 s on two, here. PYTEST_WORKERS=0 runs it in one process.
python -m pytest -n "${PYTEST_WORKERS:-2}" --dist loadfile --doctest-modules usv_gym baselines agents tests "$@"
