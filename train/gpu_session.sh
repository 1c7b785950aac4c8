#!/usr/bin/env bash
# One accelerator session of the training campaign: resumes train/runs/RUN/ckpt.pt, trains for
# at most MINUTES (default 8.5) with a large batch while every spare core renders fresh pairs,
# and writes the new checkpoint and log to $OUT/RUN/ for the caller to collect (then copy them
# back into train/runs/RUN/ and commit). Runs on a CPU too (smoke test: MINUTES=1 BATCH=4).
#
#   device tool:  bash train/gpu_session.sh v2          (carry: train/cache/textures/bank_small.npy)
#   here:         OUT=/tmp/gpu MINUTES=1 BATCH=4 bash train/gpu_session.sh v2
#
# The GPU machine has PyTorch but no network: it uses the system python when torch imports
# there, else train/.venv. Its renderer needs the texture bank: the 49 MiB bank_small.npy
# travels with the working tree (bank.npy is too large to carry).
set -euo pipefail
cd "$(dirname "$0")/.."
RUN=${1:?usage: gpu_session.sh RUN}
MINUTES=${MINUTES:-8.5}
BATCH=${BATCH:-48}
OUT=${OUT:?set OUT to the directory the caller collects}
PY=python3
"$PY" -c "import torch, numpy, PIL, tqdm" 2>/dev/null || PY=train/.venv/bin/python
CORES=$(nproc)
WORKERS=$(( CORES > 2 ? CORES - 2 : 1 ))
mkdir -p "$OUT/$RUN"
cp train/runs/"$RUN"/{ckpt.pt,log.csv,config.json} "$OUT/$RUN/"
CACHE=$(mktemp -d)/pairs
SEED=$(date +%s)
# fresh pairs from a new seed each session, rendered while the optimiser runs
"$PY" train/make_cache.py --root "$CACHE" --pairs 200000 --workers "$WORKERS" --seed "$SEED" \
    --dmax "$("$PY" -c "import json; print(json.load(open('train/runs/$RUN/config.json'))['dmax'])")" \
    > "$OUT/$RUN/render.log" 2>&1 &
GEN=$!
trap 'kill $GEN 2>/dev/null || true' EXIT
DIR=$(ls -d "$CACHE"/*/ 2>/dev/null | head -n1 || true)
for _ in $(seq 1 600); do  # wait for the first shards (at most 5 min)
    DIR=$(ls -d "$CACHE"/*/ 2>/dev/null | head -n1 || true)
    [ -n "$DIR" ] && [ "$(ls "$DIR" | grep -c '^shard_.*[0-9]\.npz$' || true)" -ge 2 ] && break
    sleep 0.5
done
"$PY" train/train.py --name "$RUN" --run-root "$OUT" --resume --cache "$DIR" \
    --minutes "$MINUTES" --batch "$BATCH" --threads 2 --val-every 500 --ckpt-every 200
echo "collected: $OUT/$RUN/ckpt.pt (copy to train/runs/$RUN/ and commit)"
