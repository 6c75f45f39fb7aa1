#!/bin/bash
# Stage 1 headroom (docs/eval.md#stage-1-headroom-what-the-paired-smoke-ratio-would-take): the
# shipped Stage-1 recipe with one thing doubled at a time (steps, width, data), each run's
# validation and trained-frame MAE beside the shipped model's, then the development split
# scored by graphs/eval.toml with the shipped Stage 1, then with the 2×-steps and the 2×-data
# ones swapped in (Stage 2 and the refiner as shipped). Every run resumes where it stopped.
# Env: PY, WORK (checkpoints, ONNX, graphs and evaluations; default /work/headroom), DATA
# (default /work/data). About 3 CPU-hours for the runs on two cores, 15 min for the evaluations.
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PY:-/work/torch-venv/bin/python}; WORK=${WORK:-/work/headroom}; DATA=${DATA:-/work/data}
G=target/release/gradeflow
mkdir -p "$WORK"
[ -e "$DATA/train/meta.json" ] || $G simulate "$DATA/train" --frames 3000 --buildings 30 --first-building 0 \
    --stride 10 --radar spectrum --max-beta 0
# Buildings 0-29 of this split are the train split's frames, bit for bit.
[ -e "$DATA/train60/meta.json" ] || $G simulate "$DATA/train60" --frames 6000 --buildings 60 --first-building 0 \
    --stride 10 --radar spectrum --max-beta 0
[ -e "$DATA/dev-raw/meta.json" ] || $G simulate "$DATA/dev-raw" --frames 1000 --buildings 10 --first-building 1000 \
    --stride 25

S1="$PY tools/train/train_stage1.py --seed 0 --val-buildings 27 28 29 --ckpt-every 250 --threads 1 --bs 8 --lr 1e-3"
$S1 --data "$DATA/train" --ckpt "$WORK/steps2x" --steps 24000 > "$WORK/steps2x.log" 2>&1 &
$S1 --data "$DATA/train" --ckpt "$WORK/wide" --steps 12000 --arch d=192 heads=6 > "$WORK/wide.log" 2>&1
$S1 --data "$DATA/train60" --ckpt "$WORK/data2x" --steps 12000 > "$WORK/data2x.log" 2>&1
wait
$PY tools/train/stage1_headroom.py --data "$DATA/train" \
    --runs shipped=- steps2x="$WORK/steps2x" wide="$WORK/wide" data2x="$WORK/data2x" | tee "$WORK/stage1.md"

# The graph's paths are relative to its file: the copies name the models absolutely.
models="$PWD/models"
sed -e "s#\"\.\./models/#\"$models/#g" graphs/eval.toml > "$WORK/eval-shipped.toml"
for r in steps2x data2x; do
    $PY tools/train/export.py --ckpt "$WORK/$r" --out "$WORK/$r-onnx" --only radar_depth
    sed -e "s#\"\.\./models/grade-sim/radar_depth.onnx\"#\"$WORK/$r-onnx/radar_depth.onnx\"#" \
        -e "s#\"\.\./models/#\"$models/#g" graphs/eval.toml > "$WORK/eval-$r.toml"
done
for g in shipped steps2x data2x; do
    $G eval --graph "$WORK/eval-$g.toml" --data "$DATA/dev-raw" --out "$WORK/dev-$g" \
        --paired grade:grade_clear_rgb --paired grade:diffusion --paired diffusion:decoded_radar \
        --paired grade:refiner --paired grade_blank_rgb:grade_clear_rgb
done
