#!/usr/bin/env bash
# tract (our runtime) against onnxruntime on the same ONNX files and inputs, one thread each,
# one after the other on the same machine: every shipped model's median and p90 latency.
#
#   tools/bench/tract_vs_ort.sh [models/grade-sim] [python with onnxruntime]
#
# Pin both to one core for steadier figures: taskset -c 1 tools/bench/tract_vs_ort.sh
set -euo pipefail
models=${1:-models/grade-sim}
python=${2:-python3}
# --workspace: the same feature set as the workspace build, so nothing is rebuilt for it
cargo build --release -q --workspace --example time_models
tract=$(target/release/examples/time_models "$models" 200)
ort=$("$python" tools/train/bench_ort.py --models "$models" --runs 200)
"$python" - "$tract" "$ort" <<'PY'
import json, os, sys
tract, ort = json.loads(sys.argv[1]), json.loads(sys.argv[2])
print(f"machine: {os.uname().nodename}, {os.cpu_count()} CPUs; one thread each, batch 1, 200 runs")
print("| model | tract median (ms) | tract p90 | onnxruntime median (ms) | ort p90 | tract / ort |")
print("|---|---:|---:|---:|---:|---:|")
for m in sorted(tract):
    t, o = tract[m], ort.get(m)
    if o is None:
        continue
    print(f"| {m} | {t['median_ms']:.2f} | {t['p90_ms']:.2f} | {o['median_ms']:.2f} | {o['p90_ms']:.2f} | {t['median_ms'] / o['median_ms']:.2f} |")
PY
