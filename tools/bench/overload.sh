#!/usr/bin/env bash
# The default graph under overload: lossless (as written) against `--profile live`, each run
# with a one-core busy loop beside it, one after the other on the same machine.
#
#   tools/bench/overload.sh [SECONDS] [OUT_DIR]     (default 60 s, docs/bench/overload)
#
# Reports per node: rate, acquisition-to-publish latency p50/p99 and drops by reason, from
# the run summaries (OUT_DIR/{lossless,live}.json). Acquisition to refined depth is the
# diffusion node's latency. Build first: cargo build --release --workspace.
set -euo pipefail
cd "$(dirname "$0")/../.."
secs=${1:-60}
out=${2:-docs/bench/overload}
mkdir -p "$out"
root=$(pwd)
tmp=$(mktemp -d)
trap 'kill $hog 2>/dev/null || true; rm -rf "$tmp"' EXIT
# A renamed copy, so a graph.toml already running on this host does not refuse it.
sed -e "s|name = \"default\"|name = \"overload-$$\"|" -e "s|\"models/|\"$root/models/|" \
    graph.toml > "$tmp/graph.toml"

load=$(cut -d' ' -f1-3 /proc/loadavg)
python3 -c 'while True: pass' &
hog=$!
for profile in lossless live; do
    args=()
    [ "$profile" = live ] && args=(--profile live)
    target/release/gradeflow run "$tmp/graph.toml" "${args[@]}" --duration "${secs}s" \
        --status-every 0 --summary "$out/$profile.json" > "$out/$profile.log" 2>&1
done

python3 - "$out" "$secs" "$load" <<'EOF'
import json, os, sys
out, secs, load = sys.argv[1], sys.argv[2], sys.argv[3]
with open("/proc/cpuinfo") as f:
    cpu = next(l.split(":", 1)[1].strip() for l in f if l.startswith("model name"))
lines = [f"# The default graph under overload ({secs} s each, a one-core busy loop beside it)\n",
         f"Machine: {os.cpu_count()} vCPUs, {cpu}; load average before the runs: {load}.",
         "Command: `tools/bench/overload.sh " + secs + "`\n"]
for profile in ["lossless", "live"]:
    s = json.load(open(f"{out}/{profile}.json"))
    lines += [f"## {profile}: {s['outcome']}\n",
              "| node | Hz | latency p50 ms | p99 ms | stale | unmatched | expired | overflow |",
              "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for node, n in s["nodes"].items():
        lines.append(f"| {node} | {n['hz']:.1f} | {n['latency_p50_ms']:.0f} | {n['latency_p99_ms']:.0f} "
                     f"| {n['dropped_stale']} | {n['dropped_unmatched']} | {n['dropped_expired']} "
                     f"| {n['dropped_overflow']} |")
    settled = ["delivered", "stale", "unmatched", "expired", "malformed", "lost_in_crash", "held"]
    unbalanced = [e for e in s["edges"] if sum(e[k] for k in settled) != e["received"]]
    lines.append(f"\nEdges: {len(s['edges'])}, unbalanced: {len(unbalanced)}\n")
open(f"{out}/overload.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
EOF
