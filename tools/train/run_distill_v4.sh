#!/bin/bash
# The distilled refiner (issue 17): progressive distillation of the shipped 8-step U-Net,
# 8 -> 4 -> 2 -> 1 DDIM steps, each student from its teacher's weights (train_distill.py).
# The teacher, rgb_guidance and the decoder are rebuilt from a model directory's files
# (from_onnx.py, bit-exact), and the U-Net's conditions come from its radar_depth.onnx
# (cache_conditions.py --from-onnx), so the students distil exactly the sampler that ships.
# Resumable: rerun the same command after an interruption. Ends with `export.py --only
# unet_4step unet_2step unet_1step`, which writes <models>/unet_<N>step.onnx and adds the
# three stages to <models>/training_manifest.json.
# Env: PY DATA CK LOGS MODELS VAL, STEPS (per student), CKPT_EVERY, SEED, THREADS.
#   tools/train/run_distill_v4.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-/work/torch-venv/bin/python}
DATA=${DATA:-/work/data/train}; VAL=${VAL:-27 28 29}
CK=${CK:-train-v4/ckpt}; LOGS=${LOGS:-train-v4/logs}; MODELS=${MODELS:-models/grade-sim}
STEPS=${STEPS:-3000}; EVERY=${CKPT_EVERY:-250}; SEED=${SEED:-0}; THREADS=${THREADS:-2}
mkdir -p "$CK" "$LOGS"
T="$PY tools/train"
N="nice -n 19"
for f in unet rgb_guidance vae_decoder; do
  [ -e "$CK/$f.pt" ] || { $N $T/from_onnx.py --models "$MODELS" --out "$CK" --only unet rgb_guidance vae_decoder \
    >> "$LOGS/from_onnx.log" 2>&1; break; }
done
[ -e "$CK/stages/conditions.json" ] || $N $T/cache_conditions.py --data "$DATA" --ckpt "$CK" \
  --from-onnx "$MODELS" --threads 1 >> "$LOGS/conditions.log" 2>&1
COMMON="--data $DATA --ckpt $CK --seed $SEED --val-buildings $VAL --ckpt-every $EVERY --threads $THREADS --steps $STEPS --bs 16 --lr 1e-4"
teacher=unet
for n in 8 4 2; do
  $N $T/train_distill.py $COMMON --teacher $teacher --teacher-steps $n >> "$LOGS/distill_$((n / 2))step.log" 2>&1
  teacher=unet_$((n / 2))step
done
$N $PY tools/train/export.py --ckpt "$CK" --out "$MODELS" --only unet_4step unet_2step unet_1step \
  >> "$LOGS/export.log" 2>&1
echo "done: $MODELS/unet_{4,2,1}step.onnx (training_manifest.json)"
