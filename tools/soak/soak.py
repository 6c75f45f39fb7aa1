#!/usr/bin/env python3
"""Soak the default graph: run it for a long time, SIGKILL a random node every --kill-every
seconds, and sample what a leak or a stall would show.

Every --sample seconds it records, for the supervisor and all its nodes together: resident
memory (VmRSS), open file descriptors, CPU time, and the /dev/shm entries and iceoryx2 node
files that exist; and, from the nodes' frame counters in /dev/shm, how many frames the
metrics node (the end of the pipeline) and the radar source have produced. At the end it
writes a Markdown table and a CSV, and checks the bars: RSS growth below 5 % between the
first and the last tenth of the run (after warm-up), no stall (the end of the pipeline
produced in every sample interval), and nothing of the graph left in /dev/shm.

    python3 tools/soak/soak.py --duration 3600 --kill-every 30 --out docs/soak

Standard library only; Linux /proc. Build first: cargo build --release --workspace.
"""

import argparse
import csv
import os
import random
import re
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
COUNTERS_HEADER = 4  # u64 words: magic, version, inputs, outputs
COUNTERS_BLOCK = 8  # u64 words per port; word 0 of an output block is frames published


def children(parent):
    """Pids whose parent is `parent`."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        ppid = int(stat[stat.rindex(")") + 2 :].split()[1])
        if ppid == parent:
            out.append(int(entry))
    return out


def node_of(pid):
    try:
        env = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    except OSError:
        return None
    for var in env:
        if var.startswith(b"GRADEFLOW_NODE="):
            return var.split(b"=", 1)[1].decode()
    return None


def rss_kb(pid):
    try:
        m = re.search(r"VmRSS:\s+(\d+)", Path(f"/proc/{pid}/status").read_text())
        return int(m.group(1)) if m else 0
    except OSError:
        return 0


def fds(pid):
    try:
        return len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return 0


def cpu_s(pid, reaped_children=False):
    """CPU seconds of `pid`, and with `reaped_children` of its children it has waited for
    (the supervisor reaps every node it restarts, so this counts killed nodes too)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return 0.0
    fields = [int(f) for f in stat[stat.rindex(")") + 2 :].split()[11:15]]
    return sum(fields if reaped_children else fields[:2]) / os.sysconf("SC_CLK_TCK")


def published(graph, node):
    """Frames the node's first output has published, from its counters file."""
    try:
        raw = Path(f"/dev/shm/gradeflow.{graph}.{node}.counters").read_bytes()
    except OSError:
        return None
    words = struct.unpack(f"{len(raw) // 8}Q", raw)
    return words[COUNTERS_HEADER] if words[3] > 0 else None


def shm_entries(graph):
    """(all /dev/shm entries, this graph's counters files, iceoryx2 node files)."""
    shm = os.listdir("/dev/shm")
    ours = [e for e in shm if e.startswith(f"gradeflow.{graph}.")]
    nodes_dir = Path("/tmp/iceoryx2/nodes")
    iox_nodes = len(list(nodes_dir.iterdir())) if nodes_dir.is_dir() else 0
    return len(shm), len(ours), iox_nodes


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--graph", default=str(ROOT / "graph.toml"))
    ap.add_argument("--duration", type=float, default=3600, help="seconds")
    ap.add_argument("--kill-every", type=float, default=30, help="seconds")
    ap.add_argument("--sample", type=float, default=30, help="seconds between samples")
    ap.add_argument("--warmup", type=float, default=60, help="seconds before the RSS baseline")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=str(ROOT / "docs" / "soak"))
    ap.add_argument("--gradeflow", default=str(ROOT / "target" / "release" / "gradeflow"))
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = random.Random(args.seed)
    # The run reads a copy, so editing the graph file meanwhile cannot change what a
    # restarted node sees; its model paths are made absolute.
    text = Path(args.graph).read_text()
    graph_name = re.search(r'^name\s*=\s*"([^"]+)"', text, re.M).group(1)
    frozen = out / "graph.toml"
    frozen.write_text(text.replace('"models/', f'"{ROOT}/models/'))

    log = open(out / "run.log", "w")
    sup = subprocess.Popen(
        [args.gradeflow, "run", str(frozen), "--duration", f"{args.duration}s",
         "--summary", str(out / "summary.json"), "--status-every", "30"],
        cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
    )
    start = time.monotonic()
    next_kill = start + args.kill_every
    next_sample = start + args.sample
    rows, kills = [], []
    prev = None
    while sup.poll() is None:
        now = time.monotonic()
        pids = children(sup.pid)
        if now >= next_kill:
            victims = [(p, node_of(p)) for p in pids if node_of(p)]
            if victims:
                pid, node = rng.choice(victims)
                os.kill(pid, signal.SIGKILL)
                kills.append((round(now - start, 1), node))
            next_kill += args.kill_every
        if now >= next_sample:
            pids = children(sup.pid)
            live = [sup.pid] + pids
            cpu = cpu_s(sup.pid, reaped_children=True) + sum(cpu_s(p) for p in pids)
            shm, ours, iox = shm_entries(graph_name)
            row = {
                "t_s": round(now - start),
                "rss_mb": round(sum(rss_kb(p) for p in live) / 1024, 1),
                "fds": sum(fds(p) for p in live),
                "shm_entries": shm,
                "counters_files": ours,
                "iceoryx2_nodes": iox,
                "cpu_s": round(cpu, 1),
                "radar_frames": published(graph_name, "radar") or 0,
                "metrics_frames": published(graph_name, "metrics") or 0,
                "kills": len(kills),
            }
            if prev:
                frames = row["radar_frames"] - prev["radar_frames"]
                row["cpu_ms_per_frame"] = (
                    round(1e3 * (row["cpu_s"] - prev["cpu_s"]) / frames, 1) if frames else None
                )
                row["metrics_hz"] = round(
                    (row["metrics_frames"] - prev["metrics_frames"]) / (row["t_s"] - prev["t_s"]), 2
                )
            rows.append(row)
            prev = row
            print(row, flush=True)
            next_sample += args.sample
        time.sleep(0.2)
    status = sup.wait()
    shm_after, ours_after, iox_after = shm_entries(graph_name)

    fields = ["t_s", "rss_mb", "fds", "shm_entries", "counters_files", "iceoryx2_nodes",
              "cpu_s", "cpu_ms_per_frame", "radar_frames", "metrics_frames", "metrics_hz", "kills"]
    with open(out / "soak.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow(r)

    steady = [r for r in rows if r["t_s"] >= args.warmup]
    tenth = max(1, len(steady) // 10)
    first = sum(r["rss_mb"] for r in steady[:tenth]) / tenth
    last = sum(r["rss_mb"] for r in steady[-tenth:]) / tenth
    growth = 100 * (last - first) / first
    stalls = [r["t_s"] for r in rows[1:] if r.get("metrics_hz") == 0]
    bars = [
        (f"RSS growth {growth:+.2f} % (first tenth {first:.1f} MB, last tenth {last:.1f} MB)", growth < 5),
        (f"intervals in which metrics produced nothing: {stalls or 'none'}", not stalls),
        (f"this graph's entries left in /dev/shm after the run: {ours_after}", ours_after == 0),
        (f"run exit status {status}", status == 0),
    ]
    with open(out / "soak.md", "w") as f:
        f.write(f"# Soak: `{Path(args.graph).name}`, {args.duration:.0f} s, a SIGKILL every "
                f"{args.kill_every:.0f} s (seed {args.seed})\n\n")
        f.write(f"Command: `python3 tools/soak/soak.py --duration {args.duration:.0f} "
                f"--kill-every {args.kill_every:.0f} --seed {args.seed}`\n\n")
        for text, ok in bars:
            f.write(f"- {'PASS' if ok else 'FAIL'}: {text}\n")
        f.write(f"- {len(kills)} kills: " + ", ".join(f"{n} at {t} s" for t, n in kills) + "\n")
        f.write(f"- after the run: {shm_after} /dev/shm entries in all, {iox_after} iceoryx2 node files\n\n")
        f.write("| " + " | ".join(fields) + " |\n|" + "---:|" * len(fields) + "\n")
        for r in rows:
            f.write("| " + " | ".join(str(r.get(k, "")) for k in fields) + " |\n")
    print((out / "soak.md").read_text())
    sys.exit(0 if all(ok for _, ok in bars) else 1)


if __name__ == "__main__":
    main()
