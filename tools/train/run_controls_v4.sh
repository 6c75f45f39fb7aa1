#!/bin/bash
# The two v4 controls (refiner, rgb_depth) trained against the shipped models of a model
# directory, with run_v4.sh's arguments: the refiner's conditions come from that directory's
# radar_depth.onnx (cache_conditions.py --from-onnx, which records the files' SHA-256), so the
# control refines exactly the Stage 1 that ships. For when the Stage-2 chain's checkpoints are
# not at hand (v4: they were lost with the training machine, MODEL_CARD.md). Resumable like
# run_v4.sh: rerun the same command after an interruption. Ends with `export.py --only
# refiner rgb_depth`, which adds the two stages to <models>/training_manifest.json.
# Env: PY DATA CK LOGS MODELS VAL, STEPS (both controls; run_v4.sh's S2_STEPS and RGBD_STEPS),
# CKPT_EVERY, SEED.
#   tools/train/run_controls_v4.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-/work/torch-venv/bin/python}
DATA=${DATA:-/work/data/train}; VAL=${VAL:-27 28 29}
CK=${CK:-train-v4/ckpt}; LOGS=${LOGS:-train-v4/logs}; MODELS=${MODELS:-models/grade-sim}
STEPS=${STEPS:-10000}; EVERY=${CKPT_EVERY:-250}; SEED=${SEED:-0}
mkdir -p "$CK" "$LOGS"
T="$PY tools/train"
COMMON="--data $DATA --ckpt $CK --seed $SEED --val-buildings $VAL --ckpt-every $EVERY --threads 1 --steps $STEPS --bs 16"
N="nice -n 19"
$N $T/train_rgb_depth.py $COMMON --lr 2e-3 >> "$LOGS/rgb_depth.log" 2>&1 &
lane2=$!
$N $T/cache_conditions.py --data "$DATA" --ckpt "$CK" --from-onnx "$MODELS" --threads 1 >> "$LOGS/conditions.log" 2>&1
$N $T/train_refiner.py $COMMON --lr 1e-3 >> "$LOGS/refiner.log" 2>&1
wait $lane2 || { echo "rgb_depth failed: $LOGS/rgb_depth.log"; exit 1; }
$N $PY tools/train/export.py --ckpt "$CK" --out "$MODELS" --only refiner rgb_depth >> "$LOGS/export.log" 2>&1
echo "done: $MODELS/refiner.onnx, $MODELS/rgb_depth.onnx (training_manifest.json)"
