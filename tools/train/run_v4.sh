#!/bin/bash
# GRADE-sim v4 recipe: data -> Stage 1 -> frozen autoencoder -> cached conditions -> Stage 2
# (U-Net + rgb_guidance) and the two controls (refiner, rgb_depth) -> ONNX export with parity
# and training_manifest.json. Fixed step counts; every stage checkpoints every CKPT_EVERY steps
# and resumes, and a stage already done is skipped, so rerunning this script after an
# interruption continues where it stopped. Two lanes of one torch thread each (2 cores),
# balanced by the measured CPU seconds per step (README):
#   lane 1: stage1, (autoencoder done), cache_conditions, stage2, refiner
#   lane 2: autoencoder, rgb_depth
# The refiner runs stage2's steps, batch size and seed (so the same batches of the same frames).
# Env: PY DATA CK LOGS OUT VAL (validation building seeds), the step counts S1_STEPS AE_STEPS
# S2_STEPS RGBD_STEPS (the refiner runs S2_STEPS), STEPS_SCALE (multiplies them all: 0.01 for
# a dry run), CKPT_EVERY, SEED.
#   tools/train/run_v4.sh                                    # the real run (see README for hours)
#   DATA=/tmp/v4dev/train VAL=5 CK=/tmp/v4ck OUT=/tmp/v4out LOGS=/tmp/v4logs STEPS_SCALE=0.01 tools/train/run_v4.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-/work/torch-venv/bin/python}
DATA=${DATA:-/work/data/train}; VAL=${VAL:-27 28 29}
CK=${CK:-/work/ckpt4}; LOGS=${LOGS:-/work/train-logs4}; OUT=${OUT:-/work/stage-models4}
SCALE=${STEPS_SCALE:-1}; SEED=${SEED:-0}
steps() { $PY -c "print(max(8, round($1 * $SCALE)))"; }
S1=$(steps ${S1_STEPS:-12000}); AE=$(steps ${AE_STEPS:-6000}); S2=$(steps ${S2_STEPS:-10000}); RGBD=$(steps ${RGBD_STEPS:-10000})
EVERY=${CKPT_EVERY:-$($PY -c "print(max(4, min(250, $S2 // 8)))")}
mkdir -p "$CK" "$LOGS" "$OUT"
T="$PY tools/train"
COMMON="--data $DATA --ckpt $CK --seed $SEED --val-buildings $VAL --ckpt-every $EVERY --threads 1"
N="nice -n 19"
echo "steps: stage1 $S1, autoencoder $AE, stage2 + refiner $S2, rgb_depth $RGBD; checkpoints every $EVERY; logs in $LOGS"

$N $T/train_autoencoder.py $COMMON --steps $AE --bs 32 --lr 2e-3 >> "$LOGS/autoencoder.log" 2>&1 &&
    $N $T/train_rgb_depth.py $COMMON --steps $RGBD --bs 16 --lr 2e-3 >> "$LOGS/rgb_depth.log" 2>&1 &
lane2=$!
$N $T/train_stage1.py $COMMON --steps $S1 --bs 8 --lr 1e-3 >> "$LOGS/stage1.log" 2>&1
until [ -e "$CK/stages/autoencoder.json" ]; do  # lane 2's first stage
    kill -0 $lane2 2>/dev/null || { [ -e "$CK/stages/autoencoder.json" ] || { echo "autoencoder failed: $LOGS/autoencoder.log"; exit 1; }; }
    sleep 10
done
$N $T/cache_conditions.py --data "$DATA" --ckpt "$CK" --threads 1 >> "$LOGS/conditions.log" 2>&1
$N $T/train_stage2.py $COMMON --steps $S2 --bs 16 --lr 1e-3 --p-zero 0.5 --p-black 0.05 >> "$LOGS/stage2.log" 2>&1
$N $T/train_refiner.py $COMMON --steps $S2 --bs 16 --lr 1e-3 >> "$LOGS/refiner.log" 2>&1
wait $lane2 || { echo "lane 2 failed: $LOGS/autoencoder.log, $LOGS/rgb_depth.log"; exit 1; }
if [ ! -e "$OUT/training_manifest.json" ]; then
    $N $PY tools/train/export.py --ckpt "$CK" --out "$OUT" >> "$LOGS/export.log" 2>&1
fi
echo "done: $OUT (training_manifest.json: seeds, steps, hashes, validation)"
