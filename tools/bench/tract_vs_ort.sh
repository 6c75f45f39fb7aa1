#!/usr/bin/env bash
# tract (our runtime) against onnxruntime on the same ONNX files and inputs, one thread each,
# in one process (nodes/onnx/examples/time_models.rs: the two backends alternate in rounds):
# every shipped model's median and p90 latency and the tract / onnxruntime ratio.
#
#   tools/bench/tract_vs_ort.sh [models/grade-sim] [runs] [libonnxruntime.so]
#
# The library defaults to the one core/python/install.sh puts in .venv. Pin to one core for
# steadier figures: taskset -c 1 tools/bench/tract_vs_ort.sh
set -euo pipefail
models=${1:-models/grade-sim}
runs=${2:-200}
# --workspace: the same feature set as the workspace build, so nothing is rebuilt for it
cargo build --release -q --workspace --example time_models
echo "machine: $(uname -n), $(grep -c ^processor /proc/cpuinfo) CPUs ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)); load:$(uptime | sed 's/.*load average://')"
target/release/examples/time_models "$models" "$runs" ${3:+"$3"}
