#!/usr/bin/env bash
# Create .venv and install usv-gym with every extra the tests and the main jobs use: rl (torch,
# Stable-Baselines3, sb3-contrib, pydantic, TensorBoard), zoo (rl_zoo3), mpc (casadi), ray, video
# (moviepy) and the test tools. torch is pinned first to the CPU wheel (any other torch
# requirement resolved by pip would pull a multi-GB CUDA build). The environment alone needs
# none of the extras: `pip install usv-gym` is gymnasium, numpy, scipy, numba and matplotlib.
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
       && python -m pip install -q -e ".[test,rl,zoo,mpc,ray,video]"; } > "$log" 2>&1; then
  cat "$log"
  echo "installation failed; the full pip output is above (and in $log)" >&2
  exit 1
fi
