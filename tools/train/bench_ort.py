"""Time each shipped model in onnxruntime, ONE thread (intra=1, inter=1, sequential), batch 1,
on the parity inputs: 200 runs after 20 warm-up runs. Prints JSON {model: {median_ms, p90_ms}}.

    python tools/train/bench_ort.py --models models/grade-sim [--runs 200]
"""
import argparse
import glob
import json
import os
import time

import numpy as np
import onnxruntime as ort

MODELS = ["radar_depth", "rgb_guidance", "vae_encoder", "vae_decoder", "unet", "rgb_depth"]


def session(path):
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    return ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default="models/grade-sim")
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--warmup", type=int, default=20)
    a = ap.parse_args()
    res = {}
    for m in MODELS:
        p = os.path.join(a.models, f"{m}.onnx")
        if not os.path.exists(p):
            continue
        s = session(p)
        feeds = {}
        for i in s.get_inputs():
            feeds[i.name] = np.load(os.path.join(a.models, "parity", m, f"in.{i.name}.npy"))
        for _ in range(a.warmup):
            s.run(None, feeds)
        t = []
        for _ in range(a.runs):
            t0 = time.perf_counter()
            s.run(None, feeds)
            t.append((time.perf_counter() - t0) * 1e3)
        res[m] = {"median_ms": round(float(np.median(t)), 3), "p90_ms": round(float(np.percentile(t, 90)), 3)}
    if "unet" in res and "vae_encoder" in res and "vae_decoder" in res:
        res["diffusion_8_steps_estimate"] = {"median_ms": round(
            res["vae_encoder"]["median_ms"] + res["vae_decoder"]["median_ms"] + 8 * res["unet"]["median_ms"], 3)}
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
