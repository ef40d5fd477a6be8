#!/usr/bin/env bash
# Create .venv and install usv-gym with its test tools, the Ray extra (sweeps over seeds,
# scenarios and agents run on Ray, local by default) and the MPC extra (CasADi). torch is pinned
# first to the CPU wheel (any other torch requirement resolved by pip would pull a multi-GB CUDA
# build).
# pip's output goes to .venv/install.log and is shown only if something fails.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "creating .venv and installing usv-gym (first run: about a minute)"
  "$PY" -m venv .venv
fi
. .venv/bin/activate
log=.venv/install.log
if ! { python -m pip install -q "torch==2.13.0" \
       && python -m pip install -q -e ".[test,ray,mpc]"; } > "$log" 2>&1; then
  cat "$log"
  echo "installation failed; the full pip output is above (and in $log)" >&2
  exit 1
fi
