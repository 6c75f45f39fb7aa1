#!/bin/bash
# Phases B + C of run_all.sh: latent cache + Stage 2, Stage 3, then export, held-out
# evaluation and the ORT benchmark.
set -e
cd "$(dirname "$0")/../.."
PY=${PY:-/work/venv-train/bin/python}
CK=${CK:-/work/ckpt}; LOGS=${LOGS:-/work/train-logs}; DATA=${DATA:-/work/data/train}
OUT=${OUT:-models/grade-sim}; TEST=${TEST:-/work/data/test}
$PY tools/train/train_stage2.py --data "$DATA" --ckpt "$CK" --threads 2 --minutes ${S2_MIN:-22} > "$LOGS/stage2.log" 2>&1
$PY tools/train/train_stage3.py --data "$DATA" --ckpt "$CK" --threads 2 --minutes ${S3_MIN:-15} > "$LOGS/stage3.log" 2>&1
$PY tools/train/export.py --ckpt "$CK" --out "$OUT" > "$LOGS/export.log" 2>&1
$PY tools/train/evaluate.py --data "$TEST" --models "$OUT" --threads 2 --out "$CK/eval_test.json" > "$LOGS/eval.log" 2>&1
$PY tools/train/bench_ort.py --models "$OUT" > "$CK/bench_ort.json" 2> "$LOGS/bench.log"
