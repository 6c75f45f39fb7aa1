"""The frozen models' outputs for every frame of the train split, computed once after Stage 1
and the autoencoder: <ckpt>/radar_pred.npy (Stage-1 depth, float32 metres [N, 128, 256]; the
refiner control's input) and <ckpt>/latents.npz (z0 = E(norm(gt)), z_c = E(norm(radar depth)):
Stage 2's target and condition). Manifest stages/conditions.json records the SHA-256 of the
weights it used; a rerun with other weights is refused, one with the same weights skipped."""
import argparse
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402
import data as D  # noqa: E402
from config import build_one  # noqa: E402

UPSTREAM = ("radar_depth", "vae_encoder")


def upstream_hashes(ckpt):
    return {n: C.weights_sha256(C.load_state(ckpt, n)) for n in UPSTREAM}


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", default="/work/data/train")
    ap.add_argument("--ckpt", default="/work/ckpt4")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    mp = C.stage_manifest_path(a.ckpt, "conditions")
    up = upstream_hashes(a.ckpt)
    if os.path.exists(mp):
        import json
        with open(mp) as f:
            had = json.load(f)["inputs"]
        if had != up:
            raise SystemExit(f"{mp}: cached from other weights than {a.ckpt}'s {', '.join(UPSTREAM)}; "
                             "remove radar_pred.npy, latents.npz and the manifest to recompute")
        print(f"conditions: done ({mp}), skipped", flush=True)
        return
    t0 = time.time()
    s = D.Split(a.data)
    rd, enc = build_one("radar_depth"), build_one("vae_encoder")
    rd.load_state_dict(C.load_state(a.ckpt, "radar_depth"))
    enc.load_state_dict(C.load_state(a.ckpt, "vae_encoder"))
    rd.eval()
    enc.eval()
    rp = np.zeros((s.n, 128, 256), np.float32)
    z0, zc = [], []
    with torch.no_grad():
        for i in range(0, s.n, 16):
            idx = np.arange(i, min(i + 16, s.n))
            r = rd(D.t_radar(s, idx))
            rp[idx] = r[:, 0].numpy()
            z0.append(enc(D.norm_depth(D.t_depth(s, idx))).numpy())
            zc.append(enc(D.norm_depth(r)).numpy())
            if i % 400 == 0:
                print(f"conditions {i}/{s.n}", flush=True)
    out = {}
    for name, save in (("radar_pred.npy", lambda f: np.save(f, rp)),
                       ("latents.npz", lambda f: np.savez(f, z0=np.concatenate(z0), zc=np.concatenate(zc)))):
        p = os.path.join(a.ckpt, name)
        with open(p + ".tmp", "wb") as f:
            save(f)
        os.replace(p + ".tmp", p)
        out[name] = C.file_sha256(p)
    os.makedirs(os.path.dirname(mp), exist_ok=True)
    C.write_json_atomic({"stage": "conditions", "args": vars(a), "inputs": up, "outputs": out,
                         "frames": int(s.n), "wall_s": round(time.time() - t0, 1)}, mp)


def load(ckpt):
    """(radar_pred [N,128,256] mmap, z0 [N,4,16,32], zc [N,4,16,32])."""
    z = np.load(os.path.join(ckpt, "latents.npz"))
    return np.load(os.path.join(ckpt, "radar_pred.npy"), mmap_mode="r"), z["z0"], z["zc"]


if __name__ == "__main__":
    main()
