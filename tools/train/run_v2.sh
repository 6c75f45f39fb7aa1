#!/bin/bash
# GRADE-sim v2 recipe (what models/grade-sim/ ships since v2; see MODEL_CARD.md). Starts from
# the v1 checkpoints in $CK1 (run_all.sh): Stage 1 and rgb_depth are kept as they are; the
# autoencoder is continued with radar-like inputs; the x0-residual U-Net and rgb_guidance are
# trained jointly (train_stage23.py). Every process nice 19, 2 torch threads.
# Env: PY, DATA, TEST, CK1 (v1 checkpoints), CK (v2 checkpoints), LOGS, OUT, VAE_MIN, S23_MIN.
set -e
cd "$(dirname "$0")/../.."
PY=${PY:-/work/venv-train/bin/python}; N="nice -n 19"
DATA=${DATA:-/work/data/train}; TEST=${TEST:-/work/data/test}
CK1=${CK1:-/work/ckpt}; CK=${CK:-/work/ckpt2}; LOGS=${LOGS:-/work/train-logs2}; OUT=${OUT:-/work/stage-models}
mkdir -p "$CK" "$LOGS" "$OUT"
cp "$CK1/radar_depth.pt" "$CK1/rgb_depth.pt" "$CK/"
$N $PY tools/train/cache_radar.py --data "$DATA" --ckpt "$CK" --threads 2 > "$LOGS/cache_radar.log" 2>&1
$N $PY tools/train/train_vae.py --data "$DATA" --ckpt "$CK" --init "$CK1" --radar-pred "$CK/radar_pred_train.npy" \
    --threads 2 --bs 32 --crop 64 128 --lr 5e-4 --minutes ${VAE_MIN:-25} --seed 0 > "$LOGS/vae.log" 2>&1
$N $PY tools/train/train_stage23.py --data "$DATA" --ckpt "$CK" --init "$CK1" --threads 2 --bs 16 --lr 1e-3 \
    --p-zero 0.5 --p-black 0.05 --minutes ${S23_MIN:-48} --seed 0 > "$LOGS/stage23.log" 2>&1
$N $PY tools/train/export.py --ckpt "$CK" --out "$OUT" --only vae_encoder vae_decoder unet rgb_guidance > "$LOGS/export.log" 2>&1
$N $PY tools/train/evaluate.py --data "$TEST" --models "$OUT" --threads 1 --out "$CK/eval_test.json" > "$LOGS/eval.log" 2>&1
