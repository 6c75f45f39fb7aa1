#!/usr/bin/env bash
# The default graph idle on two builds in turns, so that the VM's drift falls on both: per
# run, each node's CPU per source frame, the graph's total and acquisition → refined depth.
#
#   tools/bench/compare_builds.sh BEFORE_BIN AFTER_BIN [RUNS] [FRAMES] [OUT_DIR]
#
# BEFORE_BIN and AFTER_BIN are release binary directories (each with `gradeflow` and its
# nodes, which the runner finds beside itself). A build of an earlier commit, kept apart
# from this checkout's target directory:
#
#   git worktree add /tmp/before REV
#   (cd /tmp/before && CARGO_TARGET_DIR=/tmp/before-target cargo build --release --workspace)
#   tools/bench/compare_builds.sh /tmp/before-target/release target/release
set -euo pipefail
cd "$(dirname "$0")/../.."
before=${1:?BEFORE_BIN}
after=${2:?AFTER_BIN}
runs=${3:-3}
frames=${4:-300}
out=${5:-$(mktemp -d)}
mkdir -p "$out"
nodes=(radar camera fft cfar radar_depth rgb_guidance diffusion metrics)
with_cpu=$(grep "model name" /proc/cpuinfo | head -1 | cut -d: -f2)
echo "Machine: $(nproc) vCPUs,$with_cpu. $frames frames a run, idle. before: $before; after: $after"
echo
echo "| run | build | load (1 min) | $(IFS='|'; echo "${nodes[*]}" | sed 's/|/ | /g') | all, CPU ms/frame | refined depth p50 / p99 ms |"
echo "|---|---|---:|$(printf -- '---:|%.0s' "${nodes[@]}")---:|---:|"
for i in $(seq "$runs"); do
    for build in before after; do
        bin=$([ "$build" = before ] && echo "$before" || echo "$after")
        graph="$out/$build-$i.toml"
        sed -e "s|name = \"default\"|name = \"compare-$build-$$\"|" -e "s|\"models/|\"$PWD/models/|" \
            graph.toml > "$graph"
        load=$(cut -d' ' -f1 /proc/loadavg)
        "$bin/gradeflow" run "$graph" --frames "$frames" --status-every 0 \
            --summary "$out/$build-$i.json" > "$out/$build-$i.log" 2>&1
        python3 - "$out/$build-$i.json" "$i" "$build" "$load" "${nodes[@]}" <<'PY'
import json, sys
path, run, build, load, *nodes = sys.argv[1:]
s = json.load(open(path))
per_frame = lambda n: f"{s['nodes'][n]['cpu_ms'] / s['source_frames']:.1f}"
d = s["nodes"]["diffusion"]
print(f"| {run} | {build} | {load} | " + " | ".join(per_frame(n) for n in nodes)
      + f" | **{s['cpu_ms_per_frame']:.1f}** | {d['latency_p50_ms']:.0f} / {d['latency_p99_ms']:.0f} |")
PY
    done
done
