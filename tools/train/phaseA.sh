#!/bin/bash
# Phase A of run_all.sh: Stage 1 on one thread, in parallel with the autoencoder then the
# RGB-only baseline on the other.
set -e
cd "$(dirname "$0")/../.."
PY=${PY:-/work/venv-train/bin/python}
CK=${CK:-/work/ckpt}; LOGS=${LOGS:-/work/train-logs}; DATA=${DATA:-/work/data/train}
mkdir -p "$CK" "$LOGS"
$PY tools/train/train_stage1.py --data "$DATA" --ckpt "$CK" --threads 1 --minutes ${S1_MIN:-25} > "$LOGS/stage1.log" 2>&1 &
P1=$!
( $PY tools/train/train_vae.py --data "$DATA" --ckpt "$CK" --threads 1 --minutes ${VAE_MIN:-13} > "$LOGS/vae.log" 2>&1 &&
  $PY tools/train/train_rgb_depth.py --data "$DATA" --ckpt "$CK" --threads 1 --minutes ${RGBD_MIN:-11} > "$LOGS/rgb_depth.log" 2>&1 ) &
P2=$!
wait $P1; wait $P2
