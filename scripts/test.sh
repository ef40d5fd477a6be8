#!/usr/bin/env bash
# Set up (idempotent) and run the whole test suite: lint, format, the types, the import layers,
# then pytest with doctests.  `scripts/test.sh --quick`: the environment's, the controllers' and
# the agent files' contracts only (about 600 tests, 16 s of CPU measured here with the kernels
# compiled), no linters; extra arguments go to pytest either way.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
if [[ "${1:-}" == "--quick" ]]; then
  shift
  QUICK=(
    tests/usv_gym/test_bad_input.py tests/usv_gym/test_bounds.py tests/usv_gym/test_env.py
    tests/usv_gym/test_info.py tests/usv_gym/test_model.py tests/usv_gym/test_references.py
    tests/usv_gym/test_scenarios.py tests/usv_gym/test_seeds.py tests/usv_gym/test_safety.py
    tests/usv_gym/test_fuzz_entry_points.py
    tests/baselines/test_params.py tests/baselines/test_common.py tests/baselines/test_paper_guarantees.py
    tests/baselines/test_fuzz_controllers.py
    tests/agents/test_config.py tests/agents/test_stats.py
  )
  exec python -m pytest -p no:xdist "${QUICK[@]}" "$@"
fi
ruff check usv_gym baselines agents tests benchmarks
ruff format --check usv_gym baselines agents tests benchmarks
mypy  # usv_gym and baselines ([tool.mypy] in pyproject.toml)
lint-imports  # the layers of pyproject.toml: agents > baselines > usv_gym, and agents/ by life cycle
# Both cores (pytest-xdist; a test file stays on one worker, so its fixtures are built once there):
# the suite took 279 s on one core (warm kernel cache) and 270 s on two (fresh cache), here. PYTEST_WORKERS=0 runs it in one process.
python -m pytest -n "${PYTEST_WORKERS:-2}" --dist loadfile --doctest-modules usv_gym baselines agents tests "$@"
