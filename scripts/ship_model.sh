#!/usr/bin/env bash
# Ships a trained checkpoint as the embedded default model and regenerates everything
# that depends on it: safetensors + ONNX export, int8/fp16 blobs, the parity fixture,
# evaluation of f32 / fp16 / int8 on the shared scenes, the int8-vs-f32 comparison, the
# bench, the results tables and the montage.
#   scripts/ship_model.sh train/runs/tiny0/ckpt.pt [NAME]
# Needs train/.venv (train/setup.sh) and scripts/.venv (scripts/setup-eval.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
CKPT=${1:?usage: scripts/ship_model.sh CKPT [NAME]}
NAME=${2:-urs-tiny}
DATA=${DATA:-../shared/data/stereo}
export OMP_WAIT_POLICY=PASSIVE
PY=train/.venv/bin/python
mkdir -p out/ship docs/results

echo "== export $CKPT"
$PY train/export.py "$CKPT" --out out/ship/model --name "$NAME"
cp out/ship/model.safetensors models/default.safetensors
echo "== parity fixture from the trained weights"
$PY train/make_fixture.py --ckpt "$CKPT"

echo "== blobs"
cargo build --release -q -p host-sim
HS=target/release/host-sim
$HS quantize --precision int8 --out models/default.int8.urs
$HS quantize --precision fp16 --out models/default.fp16.urs
cargo build --release -q -p host-sim   # re-embed the new model and blobs
echo "== golden firmware digest (tests/tests/engine_simd.rs, scripts/cross-check.sh)"
FW_DIGEST=$(cargo run --release -q -p host-sim --example firmware_digest -- digest models/default.int8.urs firmware/data 96 64 \
  | sed -nE 's/^digest (disp=[0-9a-f]+ unc=[0-9a-f]+).*/\1/p')
[ -n "$FW_DIGEST" ] || { echo "no firmware digest" >&2; exit 1; }
mkdir -p tests/fixtures/golden
{ echo "# int8 digest of the firmware frame (firmware/data, 96x64) with models/default.int8.urs ($NAME, from $CKPT)."
  echo "# Written by scripts/ship_model.sh (host-sim/examples/firmware_digest.rs) on $(date -u +%Y-%m-%d); every later engine"
  echo "# change must reproduce it (tests/tests/engine_simd.rs) and every QEMU target prints it (scripts/cross-check.sh)."
  echo "$FW_DIGEST"; } > tests/fixtures/golden/firmware_frame_int8.txt
echo "== generated doc tables (memory-layout.md, docs/MODEL-FILES.md; PERFORMANCE.md: cross-check.sh insn-count)"
cargo run --release -q -p host-sim --example regen_docs

echo "== eval"
for P in f32 fp16 int8; do
  PIC=(); [ "$P" = int8 ] && PIC=(--pictures out/ship/pictures_int8)
  $HS eval --data "$DATA" --precision $P --json docs/results/eval_$P.json "${PIC[@]}" | tee docs/results/eval_$P.txt
done
echo "== compare"
$HS compare --data "$DATA" --json docs/results/compare.json | tee docs/results/compare.txt
echo "== bench"
$HS bench --width 320 --height 240 --repeats 5 --json docs/results/bench.json | tee docs/results/bench.txt
$HS memory --width 320 --height 240 --precision int8 --png docs/img/arena_320x240_int8.png > /dev/null

RUN_DIR=$(dirname "$CKPT")
LOGS=("$RUN_DIR/log.csv")
[ -f "$RUN_DIR-zero-unc/log.csv" ] && LOGS+=("$RUN_DIR-zero-unc/log.csv")   # the ablation beside it
scripts/.venv/bin/python scripts/plot_campaign.py "docs/img/campaign_$(basename "$RUN_DIR").png" "${LOGS[@]}"
echo "== tables and montage"
scripts/.venv/bin/python scripts/montage.py --pictures out/ship/pictures_int8 --sgbm-pictures docs/results/sgbm_pictures \
  --data "$DATA" --out docs/img/results_montage.png --title "URS-Tiny int8 (ours) vs OpenCV StereoSGBM"
python3 scripts/results_table.py --ours docs/results/eval_f32.json --ours docs/results/eval_fp16.json --ours docs/results/eval_int8.json \
  --sgbm docs/results/sgbm.json --out docs/results/RESULTS.md --montage docs/img/results_montage.png
echo "done: review docs/results/, then commit models/, tests/fixtures/{parity,golden}/, docs/"
