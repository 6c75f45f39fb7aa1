#!/usr/bin/env bash
# The default graph's CPU budget: one run on the machine as it is, then the same run beside a
# one-core busy loop, one after the other. Issue 15's bar: ≤ 90 ms of CPU per frame in all,
# and ≥ 9.5 Hz with no drops beside the busy loop.
#
#   tools/bench/budget.sh [FRAMES] [OUT_DIR]     (default 300 frames, docs/bench/budget)
#   GRAPH=other.toml tools/bench/budget.sh ...    (a variant of the default graph; its model
#                                                  paths relative to the repository root)
#   SAMPLES=4 tools/bench/budget.sh ...           (the diffusion node draws 4 samples a frame
#                                                  and publishes their spread, `uncertainty`)
#   STEPS=1 tools/bench/budget.sh ...             (the diffusion node takes 1 DDIM step; with
#   DISTILLED=false                                 the teacher undistilled, not the student)
#   FAST_AUTOENCODER=true tools/bench/budget.sh   (the diffusion node on the distilled
#                                                  autoencoder, vae_*_fast.onnx)
#   GRADEFLOW_HEAP=system tools/bench/budget.sh   (nodes on the C library's heap defaults,
#                                                  the control of core/src/heap.rs)
#
# Per node: CPU per source frame (a node that handles only some frames, like metrics with
# score_every, counts at its share), rate, latency and drops, from the run summaries
# (OUT_DIR/{idle,hog}.json). Acquisition to refined depth is the diffusion node's latency.
# Build first: cargo build --release --workspace.
set -euo pipefail
cd "$(dirname "$0")/../.."
frames=${1:-300}
out=${2:-docs/bench/budget}
mkdir -p "$out"
root=$(pwd)
tmp=$(mktemp -d)
hog=
trap '[ -n "$hog" ] && kill $hog 2>/dev/null; rm -rf "$tmp"' EXIT
# A renamed copy, so a graph.toml already running on this host does not refuse it.
sed -e "s|name = \"default\"|name = \"budget-$$\"|" -e "s|\"models/|\"$root/models/|" \
    "${GRAPH:-graph.toml}" > "$tmp/graph.toml"
if [ -n "${SAMPLES:-}${STEPS:-}${DISTILLED:-}${FAST_AUTOENCODER:-}" ]; then
    python3 - "$tmp/graph.toml" "${SAMPLES:-}" "${STEPS:-}" "${DISTILLED:-}" "${FAST_AUTOENCODER:-}" <<'PY'
import re, sys
path, k, steps, distilled, fast = sys.argv[1:6]
g = open(path).read()
node = re.search(r'\[\[node\]\]\nid = "diffusion"\n.*?(?=\n\[\[node\]\]|\Z)', g, re.S)
if not node or "params = { " not in node.group(0):
    sys.exit(f"{path}: no diffusion node with inline params to set")
body = node.group(0)
if steps:
    body, n = re.subn(r"steps = \d+", f"steps = {int(steps)}", body, count=1)
    if not n:
        body = body.replace("params = { ", f"params = {{ steps = {int(steps)}, ", 1)
if distilled:
    body = body.replace("params = { ", f"params = {{ distilled = {distilled}, ", 1)
if fast:
    body = body.replace("params = { ", f"params = {{ fast_autoencoder = {fast}, ", 1)
if k:
    body = body.replace("params = { ", f"params = {{ samples = {int(k)}, ", 1)
    body += '\n[node.outputs.uncertainty]\ndtype = "f32"\nshape = [128, 256]\n'
open(path, "w").write(g[:node.start()] + body + g[node.end():])
PY
fi

loads=()
for run in idle hog; do
    if [ "$run" = hog ]; then
        python3 -c 'while True: pass' &
        hog=$!
    fi
    loads+=("$(cut -d' ' -f1-3 /proc/loadavg)")
    target/release/gradeflow run "$tmp/graph.toml" --frames "$frames" --status-every 0 \
        --summary "$out/$run.json" > "$out/$run.log" 2>&1
done

python3 - "$out" "$frames" "${GRAPH:-graph.toml}" "${SAMPLES:-}" "${STEPS:-}" "${DISTILLED:-}" "${FAST_AUTOENCODER:-}" "${loads[@]}" <<'PY'
import json, os, sys
out, frames, graph, samples, steps, distilled, fast = sys.argv[1:8]
loads = sys.argv[8:]
env = ((f"GRAPH={graph} " if graph != "graph.toml" else "") + (f"SAMPLES={samples} " if samples else "")
       + (f"STEPS={steps} " if steps else "") + (f"DISTILLED={distilled} " if distilled else "")
       + (f"FAST_AUTOENCODER={fast} " if fast else "")
       + (f"GRADEFLOW_HEAP={os.environ['GRADEFLOW_HEAP']} " if os.environ.get("GRADEFLOW_HEAP") else ""))
setting = ", ".join(x for x in [f"{samples} samples a frame" if samples else "",
                                f"{steps} DDIM step(s)" if steps else "",
                                f"distilled = {distilled}" if distilled else "",
                                f"fast_autoencoder = {fast}" if fast else ""] if x)
heap = os.environ.get("GRADEFLOW_HEAP")
with open("/proc/cpuinfo") as f:
    cpu = next(l.split(":", 1)[1].strip() for l in f if l.startswith("model name"))
runs = {r: json.load(open(f"{out}/{r}.json")) for r in ["idle", "hog"]}
lines = [f"# CPU budget of {graph}{f', diffusion with {setting}' if setting else ''}"
         f"{f', heap policy {heap}' if heap else ''} ({frames} frames a run)\n",
         f"Machine: {os.cpu_count()} vCPUs, {cpu}. Load average (1, 5, 15 min) at the start of "
         f"the idle run: {loads[0]}; of the run beside a one-core busy loop: {loads[1]}.",
         f"Command: `{env}tools/bench/budget.sh {frames}`\n",
         "| node | idle: CPU ms/frame | page faults/frame, start-up included | Hz | latency p50 / p99 ms | drops | hog: CPU ms/frame | Hz | latency p50 / p99 ms | drops |",
         "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
def cells(s, node, faults=False):
    n = s["nodes"][node]
    per_frame = lambda x: x / s["source_frames"]
    return (f"{per_frame(n['cpu_ms']):.1f} | "
            + (f"{per_frame(n['minor_faults']):.0f} | " if faults else "")
            + f"{n['hz']:.1f} | {n['latency_p50_ms']:.0f} / {n['latency_p99_ms']:.0f} | {n['dropped']}")
for node in runs["idle"]["nodes"]:
    lines.append(f"| {node} | {cells(runs['idle'], node, faults=True)} | {cells(runs['hog'], node)} |")
total = lambda s: f"**{s['cpu_ms_per_frame']:.1f}**"
drops = lambda s: sum(n["dropped"] for n in s["nodes"].values())
lines.append(f"| **all** | {total(runs['idle'])} | | | | {drops(runs['idle'])} | {total(runs['hog'])} | | | {drops(runs['hog'])} |")
for r, s in runs.items():
    settled = ["delivered", "stale", "unmatched", "expired", "malformed", "lost_in_crash", "held"]
    unbalanced = [e for e in s["edges"] if sum(e[k] for k in settled) != e["received"]]
    slow = max(s["edges"], key=lambda e: e["latency_p50_ms"] or 0)
    lines.append(f"\n{r}: {s['outcome']}, {s['source_frames']} source frames in {s['duration_s']:.1f} s; "
                 f"{len(s['edges'])} edges, {len(unbalanced)} unbalanced; slowest hop "
                 f"{slow['from']} → {slow['to']} (p50 {slow['latency_p50_ms']:.0f} ms).")
open(f"{out}/budget.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
