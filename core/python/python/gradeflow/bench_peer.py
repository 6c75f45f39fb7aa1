"""One side of `gradeflow bench ipc --transports python`, run as `python -m
gradeflow.bench_peer`: the Rust bench peer's protocol (tools/gradeflow/src/bench.rs)
through the gradeflow Python package.

The sender sends `warmup + count` messages `period_us` apart, then `burst` back to back,
each filling its whole payload in place in the loaned sample. The receiver takes the time
as soon as a set is delivered, and prints its latencies and the burst's rate as JSON.
"""

import argparse
import json
import time

import gradeflow as gf


def schedule(a):
    """(frame id, pause before it) of every message."""
    for i in range(a.warmup + a.count):
        yield i, a.period_us / 1e6
    for i in range(a.burst):
        yield a.warmup + a.count + i, 0.0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--role", choices=["tx", "rx"], required=True)
    for flag in ["--bytes", "--count", "--warmup", "--burst", "--period-us"]:
        ap.add_argument(flag, type=int, required=True)
    ap.add_argument("--endpoint", required=True, help="the bench graph file")
    a = ap.parse_args()
    contract = (
        gf.Contract("bench", "bench peer")
        .input(gf.Port("data", optional=True))
        .output(gf.Port("data", optional=True))
    )

    def tx(node):
        out = node.output("data")
        for i, pause in schedule(a):
            if pause:
                time.sleep(pause)
            with out.loan(gf.FrameMeta(i), [a.bytes]) as buf:
                buf.fill(i & 0xFF)

    def rx(node):
        paced = a.warmup + a.count
        latencies, burst_start, burst_seen = [], None, 0
        inputs = node.inputs()
        for s in inputs:
            now = gf.now_ns()
            h = s.header("data")
            if a.warmup <= h.frame_id < paced:
                latencies.append(max(now - h.pub_time_ns, 0))
            if h.frame_id >= paced:
                burst_start = burst_start or time.perf_counter()
                burst_seen += 1
            if h.frame_id + 1 >= paced + a.burst:
                break
        secs = time.perf_counter() - burst_start if burst_start else 0.0
        rate = (burst_seen - 1) / secs if secs > 0 else 0.0
        print(json.dumps({"latencies_ns": latencies, "burst_msgs_per_s": rate}), flush=True)
        # Read on to the sender's end of stream, which acknowledges it and lets it exit.
        for _ in inputs:
            pass

    gf.run(contract, tx if a.role == "tx" else rx, ["--graph", a.endpoint, "--node", a.role])


if __name__ == "__main__":
    main()
