"""How far Stage 1 moves with more training, width or data: each run's validation MAE beside
its MAE on frames it trained on, and the shipped radar_depth.onnx's, on the same frames.

    python tools/train/stage1_headroom.py --data /work/data/train --models models/grade-sim \
        --runs shipped=- steps2x=/work/headroom/steps2x wide=/work/headroom/wide

A run is NAME=CKPT, a train_stage1.py checkpoint directory (its stages/stage1.json gives the
steps, batch and --arch it was built with); CKPT "-" is the shipped ONNX file, run on
onnxruntime. MAE as train_stage1.py's validation computes it (data.batched_mae). "trained"
is --train-frames frames spread evenly over the buildings every run trained on (the
validation buildings excluded), so the gap between the two columns shows whether a run is
limited by fitting or by generalising."""
import argparse
import json
import os
import sys

import numpy as np
import onnxruntime as ort
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import data as D  # noqa: E402
from config import build_one, parse_overrides  # noqa: E402


def n_params(net):
    return f"{sum(p.numel() for p in net.parameters()) / 1e6:.2f} M parameters"


def predictor(ckpt, models):
    """(predict(split, idx) -> [B,1,H,W] tensor, description) for a run."""
    if ckpt == "-":
        sess = ort.InferenceSession(os.path.join(models, "radar_depth.onnx"), providers=["CPUExecutionProvider"])
        name = sess.get_inputs()[0].name

        def onnx_predict(s, idx):
            x = D.t_radar(s, idx).numpy()
            return torch.from_numpy(np.concatenate([sess.run(None, {name: x[i:i + 1]})[0] for i in range(len(idx))]))
        return onnx_predict, f"shipped radar_depth.onnx, {n_params(build_one('radar_depth'))}"
    with open(os.path.join(ckpt, "stages", "stage1.json")) as f:
        args = json.load(f)["args"]
    arch = args.get("arch", [])
    net = build_one("radar_depth", **parse_overrides(arch))
    net.load_state_dict(torch.load(os.path.join(ckpt, "radar_depth.pt"), map_location="cpu"))
    net.eval()
    desc = f"{args['steps']} × {args['bs']}, {n_params(net)}, {args['data']}" + (f", {' '.join(arch)}" if arch else "")

    def torch_predict(s, idx):
        return net(D.t_radar(s, idx))
    return torch_predict, desc


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="/work/data/train")
    ap.add_argument("--models", default="models/grade-sim")
    ap.add_argument("--runs", nargs="+", required=True, metavar="NAME=CKPT")
    ap.add_argument("--val-buildings", type=int, nargs="+", default=list(D.VAL_BUILDINGS))
    ap.add_argument("--trained-buildings", type=int, default=27,
                    help="buildings 0..N-1, which every run trained on, for the 'trained' column")
    ap.add_argument("--train-frames", type=int, default=300)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    s = D.Split(a.data, val_buildings=a.val_buildings)
    val = s.indices("val")
    pool = np.flatnonzero((s.building < a.trained_buildings) & ~np.isin(s.building, a.val_buildings))
    trained = pool[np.linspace(0, len(pool) - 1, a.train_frames).round().astype(int)]
    print(f"| run | what | MAE validation (m, {len(val)} frames) | MAE trained frames (m, {len(trained)}) |")
    print("|---|---|---:|---:|")
    for run in a.runs:
        name, ckpt = run.split("=", 1)
        predict, desc = predictor(ckpt, a.models)
        maes = [D.batched_mae(predict, s, frames) for frames in (val, trained)]
        print(f"| {name} | {desc} | {maes[0]:.4f} | {maes[1]:.4f} |", flush=True)


if __name__ == "__main__":
    main()
