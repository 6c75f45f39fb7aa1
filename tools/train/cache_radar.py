"""Stage-1 predictions for every frame of a split, cached once: <ckpt>/radar_pred_<name>.npy
(float32 metres, [N, 128, 256]) from the frozen <init>/radar_depth.pt. Used as the autoencoder's
radar-like inputs and for z_c = E(norm(radar_depth(spectrum))) in Stages 2/3."""
import argparse
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import data as D  # noqa: E402
from config import build  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="/work/data/train")
    ap.add_argument("--ckpt", default="/work/ckpt2")
    ap.add_argument("--name", default="train")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    s = D.Split(a.data)
    rd = build()["radar_depth"]
    rd.load_state_dict(torch.load(os.path.join(a.ckpt, "radar_depth.pt"), map_location="cpu"))
    rd.eval()
    out = np.zeros((s.n, 128, 256), np.float32)
    with torch.no_grad():
        for i in range(0, s.n, 16):
            idx = np.arange(i, min(i + 16, s.n))
            out[idx] = rd(D.t_radar(s, idx))[:, 0].numpy()
            if i % 400 == 0:
                print(f"radar cache {i}/{s.n}", flush=True)
    np.save(os.path.join(a.ckpt, f"radar_pred_{a.name}.npy"), out)


if __name__ == "__main__":
    main()
