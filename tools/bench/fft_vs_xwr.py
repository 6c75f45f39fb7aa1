#!/usr/bin/env python3
"""The FFT node against xwr's numpy RSP, side by side, on the golden frames, one core each.

Run from the repository root, in the virtual environment of tools/golden/xwr_fft_golden.py:

    python3 -m venv /tmp/xwr && /tmp/xwr/bin/pip install xwr==0.5.1 numpy \\
        && /tmp/xwr/bin/python tools/bench/fft_vs_xwr.py [--iters 300] [--cases grt hann_az16]

It builds `bench_fft` (`cargo build --release --workspace --example bench_fft`) and runs it (it prints
JSON), times xwr in this process on the same frames, both pinned to the same CPU (`--cpu`,
default the last one this process may use), and prints both with the ratio. Stages:

- `spectrum`: complex frame [64, 3, 4, 256] -> complex spectrum [64, 2, 8, 256]; the like-
  for-like comparison: xwr's `AWR1843Boost(window, size)` called on the complex frame
  against `Processor::spectrum`.
- `node`: the FFT node's per-frame work, spectrum plus the published representation
  [.., 2] = (1e-3 |X|, (angle mod 2 pi) / 2 pi). For xwr this is the RSP followed by the
  numpy equivalent of `xwr.nn.PhaseAngle` (np.abs, np.angle, % 2 pi, np.stack), which xwr
  itself only offers through torch.
- `from_int16`: the same from the raw int16 IIQQ frame (xwr's RSP converts it itself).
- `fft_calls` (Rust only): the range and Doppler FFTs alone, as rustfft runs them for this
  frame with nothing around them; the floor of `spectrum` for any implementation on rustfft,
  printed against xwr's spectrum time.

The bar (issue 3): the node's median <= 2 ms on one core and >= 5x faster than xwr.
"""

import argparse
import gc
import json
import os
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from xwr.rsp import iq_from_iiqq
from xwr.rsp.numpy import AWR1843Boost

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "tests" / "golden" / "fft"
TWO_PI = np.float32(2 * np.pi)


def cpu_model() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown"


def representation(spectrum: np.ndarray, scale: float = 1e-3) -> np.ndarray:
    """GRADE's [.., 2] tensor, the same steps as xwr.nn.PhaseAngle but in numpy."""
    magnitude = np.abs(spectrum) * np.float32(scale)
    phase = np.mod(np.angle(spectrum), TWO_PI) / TWO_PI
    return np.stack([magnitude, phase.astype(np.float32)], axis=-1)


def timings(f, frames: int, iters: int) -> dict:
    for i in range(max(5, iters // 10)):
        f(i % frames)
    gc.disable()
    ms = []
    try:
        for i in range(iters):
            t = time.perf_counter_ns()
            f(i % frames)
            ms.append((time.perf_counter_ns() - t) / 1e6)
    finally:
        gc.enable()
    ms.sort()
    q = lambda p: ms[round((len(ms) - 1) * p)]  # noqa: E731
    return {"median_ms": q(0.5), "p99_ms": q(0.99), "mean_ms": sum(ms) / len(ms),
            "min_ms": ms[0]}


def xwr_case(case: dict, iters: int) -> dict:
    raw = np.load(GOLDEN / case["frames"])
    iq = iq_from_iiqq(raw).astype(np.complex64)
    rsp = AWR1843Boost(window=case["window"], size=case["size"])
    n = raw.shape[0]
    return {
        "spectrum": timings(lambda i: rsp(iq[i:i + 1]), n, iters),
        "node": timings(lambda i: representation(rsp(iq[i:i + 1])), n, iters),
        "from_int16": timings(lambda i: representation(rsp(raw[i:i + 1])), n, iters),
    }


def rust_case(exe: Path, name: str, iters: int) -> dict:
    out = subprocess.run([str(exe), "--case", name, "--iters", str(iters)],
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--iters", type=int, default=300, help="timed frames per stage (>= 200)")
    parser.add_argument("--cases", nargs="+", default=["grt"],
                        help="cases of tests/golden/fft/golden.json")
    parser.add_argument("--cpu", type=int, default=max(os.sched_getaffinity(0)),
                        help="the CPU both sides are pinned to")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    parser.add_argument("--no-build", action="store_true", help="use the built example")
    args = parser.parse_args()
    if args.iters < 200:
        parser.error("--iters must be at least 200")

    if not args.no_build:
        subprocess.run(["cargo", "build", "--release", "--workspace", "--example",
                        "bench_fft"], cwd=ROOT, check=True)
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    exe = target / "release" / "examples" / "bench_fft"
    # Pinned after the build (which wants every core); the Rust child inherits the mask.
    os.sched_setaffinity(0, {args.cpu})

    meta = json.loads((GOLDEN / "golden.json").read_text())
    cases = {c["name"]: c for c in meta["cases"]}
    report = {
        "cpu": cpu_model(),
        "pinned_cpu": args.cpu,
        "load_average": os.getloadavg(),
        "xwr": metadata.version("xwr"),
        "numpy": np.__version__,
        "pyfftw": metadata.version("pyfftw"),
        "iters": args.iters,
        "cases": {},
    }
    print(f"CPU: {report['cpu']} (pinned to CPU {args.cpu}; load average "
          f"{report['load_average'][0]:.2f})")
    print(f"xwr {report['xwr']}, numpy {report['numpy']}, pyFFTW {report['pyfftw']}; "
          f"{args.iters} frames per stage, medians and p99 in ms\n")
    ok = True
    for name in args.cases:
        if name not in cases:
            parser.error(f"no case {name!r} in golden.json (have {sorted(cases)})")
        rust = rust_case(exe, name, args.iters)
        xwr = xwr_case(cases[name], args.iters)
        report["cases"][name] = {"rust": rust, "xwr": xwr}
        print(f"case {name}: {rust['input_shape']} -> {rust['output_shape']}, options "
              f"window={cases[name]['window']} size={cases[name]['size']}")
        print(f"  {'stage':<11} {'Rust median':>11} {'p99':>7} {'xwr median':>11} {'p99':>7} "
              f"{'xwr/Rust':>9}")
        for stage in ("spectrum", "node", "from_int16"):
            r, x = rust["stages"][stage], xwr[stage]
            ratio = x["median_ms"] / r["median_ms"]
            print(f"  {stage:<11} {r['median_ms']:>11.3f} {r['p99_ms']:>7.3f} "
                  f"{x['median_ms']:>11.3f} {x['p99_ms']:>7.3f} {ratio:>8.1f}x")
        calls = rust["stages"].get("fft_calls")
        if calls:  # null for cases with range or Doppler padding
            print(f"  {'fft_calls':<11} {calls['median_ms']:>11.3f} {calls['p99_ms']:>7.3f} "
                  f"{'':>11} {'':>7} {xwr['spectrum']['median_ms'] / calls['median_ms']:>8.1f}x  "
                  "(rustfft calls alone, against xwr's spectrum)")
        if name == "grt":
            node = rust["stages"]["node"]["median_ms"]
            ratio = xwr["node"]["median_ms"] / node
            met = node <= 2.0 and ratio >= 5.0
            ok &= met
            print(f"  bar (node <= 2 ms and >= 5x xwr): {'met' if met else 'NOT met'} "
                  f"({node:.3f} ms, {ratio:.1f}x; spectrum alone "
                  f"{xwr['spectrum']['median_ms'] / rust['stages']['spectrum']['median_ms']:.1f}x)")
        print()
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
