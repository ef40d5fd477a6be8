#!/usr/bin/env bash
# Create .venv and install usv-gym with its test tools and the Ray extra (sweeps over seeds,
# scenarios and agents run on Ray, local by default). torch is pinned first to the CPU wheel
# (any other torch requirement resolved by pip would pull a multi-GB CUDA build).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
. .venv/bin/activate
python -m pip install -q --upgrade pip >/dev/null 2>&1 || true
python -m pip install -q "torch==2.13.0"
python -m pip install -q -e ".[test,ray]"
