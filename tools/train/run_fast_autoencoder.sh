#!/bin/bash
# The autoencoder distilled from the frozen one (issue 17: the autoencoder is most of a 1-step
# refinement): train_distill_autoencoder.py on the frozen encoder and decoder rebuilt from a
# model directory's files (from_onnx.py, bit-exact) and on its Stage 1's depth of the train
# split (cache_conditions.py --from-onnx). Resumable: rerun the same command after an
# interruption. Ends with `export.py --only vae_encoder_fast vae_decoder_fast`, which writes
# <models>/vae_{en,de}coder_fast.onnx and adds the stage to <models>/training_manifest.json.
# Env: PY DATA CK LOGS MODELS VAL, STEPS, CKPT_EVERY, SEED, THREADS.
#   tools/train/run_fast_autoencoder.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-/work/torch-venv/bin/python}
DATA=${DATA:-/work/data/train}; VAL=${VAL:-27 28 29}
CK=${CK:-train-v4/ckpt-fastae}; LOGS=${LOGS:-train-v4/logs}; MODELS=${MODELS:-models/grade-sim}
STEPS=${STEPS:-6000}; EVERY=${CKPT_EVERY:-200}; SEED=${SEED:-0}; THREADS=${THREADS:-1}
mkdir -p "$CK/teacher" "$LOGS"
T="$PY tools/train"
N="nice -n 19"
for f in vae_encoder vae_decoder; do
  [ -e "$CK/teacher/$f.pt" ] || { $N $T/from_onnx.py --models "$MODELS" --out "$CK/teacher" \
    --only vae_encoder vae_decoder >> "$LOGS/from_onnx.log" 2>&1; break; }
done
[ -e "$CK/stages/conditions.json" ] || $N $T/cache_conditions.py --data "$DATA" --ckpt "$CK" \
  --from-onnx "$MODELS" --threads 1 >> "$LOGS/conditions.log" 2>&1
$N $T/train_distill_autoencoder.py --data "$DATA" --ckpt "$CK" --teacher "$CK/teacher" --seed $SEED \
  --val-buildings $VAL --ckpt-every $EVERY --threads $THREADS --steps $STEPS >> "$LOGS/autoencoder_fast.log" 2>&1
$N $PY tools/train/export.py --ckpt "$CK" --out "$MODELS" --only vae_encoder_fast vae_decoder_fast \
  >> "$LOGS/export.log" 2>&1
echo "done: $MODELS/vae_{en,de}coder_fast.onnx (training_manifest.json)"
