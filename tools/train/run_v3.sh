#!/bin/bash
# GRADE-sim v3 recipe (what models/grade-sim/ ships since v3; see MODEL_CARD.md): the v2
# checkpoints in $CK2 (run_v2.sh) with the decoder fine-tuned on the sampler's own latents
# (finetune_decoder.py); everything else is v2. Every process nice 19, 2 torch threads.
# Env: PY, DATA, TEST, CK2 (v2 checkpoints), CK (v3 checkpoints), LOGS, OUT, FT_MIN.
set -e
cd "$(dirname "$0")/../.."
PY=${PY:-/work/venv-train/bin/python}; N="nice -n 19"
DATA=${DATA:-/work/data/train}; TEST=${TEST:-/work/data/test}
CK2=${CK2:-/work/ckpt2}; CK=${CK:-/work/ckpt3}; LOGS=${LOGS:-/work/train-logs3}; OUT=${OUT:-/work/stage-models3}
mkdir -p "$CK" "$LOGS" "$OUT"
for f in radar_depth rgb_depth vae_encoder vae_decoder unet rgb_guidance; do cp "$CK2/$f.pt" "$CK/"; done
cp "$CK2/latents_train.npz" "$CK2/radar_pred_train.npy" "$CK/"
$N $PY tools/train/finetune_decoder.py --data "$DATA" --ckpt "$CK" --threads 2 --bs 16 --lr 2e-4 \
    --variants 3 --p-black 0.3 --minutes ${FT_MIN:-30} --seed 0 > "$LOGS/finetune_decoder.log" 2>&1
cp -r models/grade-sim/. "$OUT/"  # the unchanged models; the decoder is replaced below
$N $PY tools/train/export.py --ckpt "$CK" --out "$OUT" --only vae_decoder > "$LOGS/export.log" 2>&1
$N $PY tools/train/evaluate.py --data "$TEST" --models "$OUT" --threads 1 --out "$CK/eval_test.json" > "$LOGS/eval.log" 2>&1
