#!/usr/bin/env bash
# Train the four shipped agents (two side by side, one torch thread each: about 20 minutes per pair
# on a 2-core CPU), copy what is shipped into agents/trained/<name>/, then run the benchmark.
#
#   bash scripts/train_all.sh [RUNS_DIR] [BENCH_DIR]
#
# Full runs (checkpoints, TensorBoard, replay buffers) stay in RUNS_DIR (default runs/, ignored by
# git); agents/trained/<name>/ receives the pickle-free agent (manifest.json, policy.npz,
# vecnormalize.npz, reference_actions.npz, meta.json), <rank>.monitor.csv and progress*.csv
# (flat, so the package data pattern trained/*/* ships them).  Seeds are training seeds (agents.seeds.TRAIN_SEEDS); the benchmark uses the
# evaluation seeds 1e9 + k.
set -euo pipefail
cd "$(dirname "$0")/.."
. .venv/bin/activate
RUNS=${1:-runs}
BENCH=${2:-out/benchmark}
mkdir -p "$RUNS"

train() {  # name algo env seed
  python -m agents.train --algo "$2" --env "$3" --seed "$4" --out "$RUNS/$1" --no-progress > "$RUNS/$1.log" 2>&1
}

ship() {  # name
  local src="$RUNS/$1" dst="agents/trained/$1"
  rm -rf "$dst"
  mkdir -p "$dst"
  cp "$src/manifest.json" "$src/policy.npz" "$src/vecnormalize.npz" "$src/reference_actions.npz" \
     "$src/meta.json" "$src"/progress*.csv "$src"/monitor/*.monitor.csv "$dst/"
}

train sac-residual-mbc sac UnderactuatedUSV-ResidualMBC-v0 101 &
train ppo-residual-mbc ppo UnderactuatedUSV-ResidualMBC-v0 202 &
wait
train ppo-residual-annc ppo UnderactuatedUSV-ResidualANNC-v0 303 &
train td3-scratch td3 UnderactuatedUSV-v0 404 &
wait
for name in sac-residual-mbc ppo-residual-mbc ppo-residual-annc td3-scratch; do
  ship "$name"
done
du -sh agents/trained
python -m agents.benchmark --out "$BENCH" --episodes 10
