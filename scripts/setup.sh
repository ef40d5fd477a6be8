#!/usr/bin/env bash
# Create .venv and install usv-gym with every extra the tests and the main jobs use: rl (torch,
# Stable-Baselines3, sb3-contrib, pydantic, TensorBoard), zoo (rl_zoo3), mpc (casadi), ray, video
# (moviepy), data (Minari, for the offline datasets), test (the test tools) and docs (the
# documentation site). torch is pinned first to 2.13.0 (a CPU wheel where one is on pip's path;
# on a plain package index add --index-url https://download.pytorch.org/whl/cpu to get the CPU
# build, since pip would otherwise resolve a CUDA build of several GB). The environment alone
# needs none of the extras: `pip install usv-gym` is gymnasium, numpy, scipy, numba and
# matplotlib. pip runs again only when pyproject.toml or the Python version changed since the
# last install (a stamp in .venv); its output goes to .venv/install.log and is shown only if
# something fails.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv and installing usv-gym with its extras (first run: 3-6 minutes)"
  "$PY" -m venv .venv
fi
. .venv/bin/activate
stamp=.venv/usv-gym-installed
want="$(python -c 'import sys; print(sys.version)') $(sha256sum pyproject.toml | cut -d' ' -f1)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0  # installed from this pyproject.toml with this Python: nothing to do
fi
[ -f "$stamp" ] && echo "setup: pyproject.toml or Python changed; updating .venv"
log=.venv/install.log
t0=$(date +%s)
if ! { python -m pip install -q "torch==2.13.0" \
       && python -m pip install -q -e ".[test,rl,zoo,mpc,ray,video,data,docs]"; } > "$log" 2>&1; then
  cat "$log"
  echo "setup: installation failed; the full pip output is above (and in $log)" >&2
  exit 1
fi
echo "$want" > "$stamp"
echo "setup: installed in $(( $(date +%s) - t0 )) s"
