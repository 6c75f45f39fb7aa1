#!/usr/bin/env python3
"""dora-rs (Python API) peer for `gradeflow bench ipc`.

One script, two roles, started by `dora run` from a dataflow made from
dataflow.yml.in. It follows the protocol of tools/gradeflow/src/bench.rs:

  tx: for each frame of the schedule (warmup + count paced frames, `period_us` apart,
      then `burst` back-to-back ones) fill the whole payload with `i & 0xff`, stamp the
      time and send.
  rx: take the time as soon as each INPUT event is handed over, keep the latency of the
      timed frames (warmup <= frame < warmup + count) and the burst's rate, then write
      {"latencies_ns": [...], "burst_msgs_per_s": x} to the RESULT path.

Wire layout of one message: a 16-byte header (frame id, send time in ns; two
little-endian u64) followed by `bytes` payload bytes. The header is written after the
fill, just before the send call, like the Rust senders stamp `pub_time_ns`; it lives in
the payload because dora's zero-copy send (`send_output_raw`) takes its metadata when
the sample is allocated, before it is filled. The frame id is also in the metadata.

Send paths (--send):
  raw   (default) node.send_output_raw(): dora allocates the sample (zenoh shared memory
        when it fits the node's pool) and Python fills it in place; no copy on send.
  arrow node.send_output(pyarrow array): dora copies the array into a fresh sample.

Exit status: 0 on success; 1 when the receiver times out, loses frames or its input
closes early (the result file is still written, with "lost" > 0).
"""

import argparse
import json
import os
import sys
import time

import numpy as np
import pyarrow as pa
from dora import Node

HEADER = 16  # frame id (u64 LE) + send time in ns (u64 LE)


def parse_args():
    env = os.environ.get
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--role", choices=["tx", "rx"], required=True)
    p.add_argument("--bytes", type=int, default=int(env("BYTES", "0")) or None)
    p.add_argument("--count", type=int, default=int(env("COUNT", "0")) or None)
    p.add_argument("--warmup", type=int, default=int(env("WARMUP", "20")))
    p.add_argument("--burst", type=int, default=int(env("BURST", "0")))
    p.add_argument("--period-us", type=int, default=int(env("PERIOD_US", "1000")))
    p.add_argument("--send", choices=["raw", "arrow"], default=env("DORA_BENCH_SEND", "raw"))
    p.add_argument("--result", default=env("RESULT"), help="rx: where to write the JSON")
    p.add_argument("--timeout-s", type=float, default=float(env("TIMEOUT_S", "30")),
                   help="rx: give up when no message arrives for this long")
    a = p.parse_args()
    if not a.bytes or a.bytes < 1 or not a.count:
        p.error("--bytes and --count are required and must be positive")
    if a.role == "rx" and not a.result:
        p.error("rx needs --result (or RESULT)")
    return a


def schedule(a):
    """(frame id, pause before it in seconds), as bench.rs `schedule`."""
    pause = a.period_us / 1e6
    for i in range(a.warmup + a.count):
        yield i, pause
    for i in range(a.burst):
        yield a.warmup + a.count + i, 0.0


def stop_requested(node):
    """True once dora asked this node to stop (Ctrl-C, --stop-after, dora stop)."""
    ev = node.try_recv()
    return ev is not None and ev["type"] == "STOP"


def tx(a):
    node = Node()
    n = HEADER + a.bytes
    if a.send == "raw":
        for i, pause in schedule(a):
            if pause:
                if stop_requested(node):
                    return
                time.sleep(pause)
            sample = node.send_output_raw("data", n, {"frame": i})
            buf = sample.as_buffer()
            view = np.frombuffer(buf, dtype=np.uint8)
            view[HEADER:].fill(i & 0xFF)
            head = view[:HEADER].view("<u8")
            head[0] = i
            head[1] = time.time_ns()
            del head, view, buf  # release the buffer exports, or send() refuses
            sample.send()
    else:
        arr = np.empty(n, dtype=np.uint8)
        head = arr[:HEADER].view("<u8")
        for i, pause in schedule(a):
            if pause:
                if stop_requested(node):
                    return
                time.sleep(pause)
            arr[HEADER:].fill(i & 0xFF)
            head[0] = i
            head[1] = time.time_ns()
            node.send_output("data", pa.array(arr), {"frame": i})


def count_in_shm(addrs):
    """How many of the addresses lie in a /dev/shm mapping (zenoh's shared memory).

    A payload that dora delivered through the daemon instead (its fallback when the
    sender's pool was full) lies in this process's heap.
    """
    ranges = []
    with open("/proc/self/maps") as f:
        for line in f:
            parts = line.split()
            if len(parts) >= 6 and parts[5].startswith("/dev/shm/"):
                lo, hi = parts[0].split("-")
                ranges.append((int(lo, 16), int(hi, 16)))
    return sum(any(lo <= x < hi for lo, hi in ranges) for x in addrs)


def rx(a):
    node = Node()
    paced = a.warmup + a.count
    total = paced + a.burst
    lat = []
    seen = 0
    burst_seen = 0
    burst_first = burst_last = None
    why = None
    closed_at = None
    addrs = []  # where each payload lay, to tell shared memory from a copy
    while seen < total:
        ev = node.next(timeout=a.timeout_s)
        now = time.time_ns()
        if ev is None:
            why = f"event stream ended after {seen} of {total} messages"
            if closed_at is not None:
                why += f" (input closed after {closed_at})"
            break
        kind = ev["type"]
        if kind == "INPUT":
            value = ev["value"]
            if len(value) != HEADER + a.bytes:
                why = f"message of {len(value)} bytes, expected {HEADER + a.bytes}"
                break
            # pyarrow UInt8Array over the received buffer (no copy): read the header only.
            data = value.buffers()[1]
            head = np.frombuffer(data, dtype="<u8", count=2, offset=value.offset)
            frame, t = int(head[0]), int(head[1])
            addrs.append(data.address)
            seen += 1
            if a.warmup <= frame < paced:
                lat.append(max(now - t, 0))
            elif frame >= paced:
                if burst_first is None:
                    burst_first = now
                burst_last = now
                burst_seen += 1
        elif kind == "INPUT_CLOSED":
            # The sender has exited. Messages it sent over zenoh can still be in flight
            # (the close comes through the daemon), so read on until the stream ends.
            closed_at = seen
        elif kind == "STOP":
            # dora asks the node to stop (sent after the last input closes, or on
            # Ctrl-C / --stop-after); the stream ends right after, so read on.
            pass
        elif kind == "ERROR":
            err = (str(ev.get("error", "")).splitlines() or [""])[0]
            why = f"ERROR event ({err}) after {seen} of {total} messages"
            break
    # Rate over the burst, as Collector: (messages - 1) / time from first to last.
    secs = (burst_last - burst_first) / 1e9 if burst_first is not None else 0.0
    rate = (burst_seen - 1) / secs if secs > 0 else 0.0
    result = {
        "latencies_ns": lat,
        "burst_msgs_per_s": rate,
        # Diagnostics (bench.rs ignores unknown fields):
        "lost": total - seen,
        "via_shm": count_in_shm(addrs),
    }
    tmp = a.result + ".tmp"
    with open(tmp, "w") as f:
        json.dump(result, f)
    os.replace(tmp, a.result)
    if why is not None or seen < total:
        print(f"dora bench rx: {why}", file=sys.stderr, flush=True)
        return 1
    return 0


def main():
    a = parse_args()
    if a.role == "tx":
        tx(a)
        return 0
    return rx(a)


if __name__ == "__main__":
    sys.exit(main())
