"""The frozen models' outputs for every frame of the train split, computed once after Stage 1
and the autoencoder: <ckpt>/radar_pred.npy (Stage-1 depth, float32 metres [N, 128, 256]; the
refiner control's input) and <ckpt>/latents.npz (z0 = E(norm(gt)), z_c = E(norm(radar depth)):
Stage 2's target and condition). Manifest stages/conditions.json records the SHA-256 of the
weights it used; a rerun with other weights is refused, one with the same weights skipped.
--from-onnx DIR computes them from a model directory's radar_depth.onnx and vae_encoder.onnx
(onnxruntime, one thread) instead of the checkpoints, recording the files' SHA-256: for
training the controls against shipped models whose checkpoints are not at hand."""
import argparse
import json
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


def onnx_hashes(model_dir):
    return {n: {"onnx_sha256": C.file_sha256(os.path.join(model_dir, f"{n}.onnx"))} for n in UPSTREAM}


def torch_models(ckpt):
    """batch -> (radar depth, E(norm(gt)), E(norm(radar depth))) from the checkpoints."""
    rd, enc = build_one("radar_depth"), build_one("vae_encoder")
    rd.load_state_dict(C.load_state(ckpt, "radar_depth"))
    enc.load_state_dict(C.load_state(ckpt, "vae_encoder"))
    rd.eval()
    enc.eval()

    def run(radar, gt):
        r = rd(radar)
        return r[:, 0].numpy(), enc(D.norm_depth(gt)).numpy(), enc(D.norm_depth(r)).numpy()
    return run


def onnx_models(model_dir, threads):
    """The same from the exported files (onnxruntime); they take one frame at a time."""
    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads, so.inter_op_num_threads = threads, 1
    rd, enc = (ort.InferenceSession(os.path.join(model_dir, f"{n}.onnx"), so) for n in UPSTREAM)
    one = lambda sess, x: sess.run(None, {sess.get_inputs()[0].name: x})[0]

    def run(radar, gt):
        r = np.concatenate([one(rd, radar[i:i + 1].numpy()) for i in range(len(radar))])
        e = lambda d: np.concatenate([one(enc, d[i:i + 1].numpy()) for i in range(len(d))])
        return r[:, 0], e(D.norm_depth(gt)), e(D.norm_depth(torch.from_numpy(r)))
    return run


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", default="/work/data/train")
    ap.add_argument("--ckpt", default="/work/ckpt4")
    ap.add_argument("--from-onnx", metavar="DIR", help="a model directory's ONNX files instead of the checkpoints")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    mp = C.stage_manifest_path(a.ckpt, "conditions")
    up = onnx_hashes(a.from_onnx) if a.from_onnx else upstream_hashes(a.ckpt)
    if os.path.exists(mp):
        with open(mp) as f:
            had = json.load(f)["inputs"]
        if had != up:
            raise SystemExit(f"{mp}: cached from other weights than {a.ckpt}'s {', '.join(UPSTREAM)}; "
                             "remove radar_pred.npy, latents.npz and the manifest to recompute")
        print(f"conditions: done ({mp}), skipped", flush=True)
        return
    t0 = time.time()
    s = D.Split(a.data)
    models = onnx_models(a.from_onnx, a.threads) if a.from_onnx else torch_models(a.ckpt)
    rp = np.zeros((s.n, 128, 256), np.float32)
    z0, zc = [], []
    with torch.no_grad():
        for i in range(0, s.n, 16):
            idx = np.arange(i, min(i + 16, s.n))
            rp[idx], z, z_c = models(D.t_radar(s, idx), D.t_depth(s, idx))
            z0.append(z)
            zc.append(z_c)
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


def inputs(ckpt):
    """The upstream weights the cached conditions came from (their manifest's record)."""
    with open(C.stage_manifest_path(ckpt, "conditions")) as f:
        return json.load(f)["inputs"]


def load(ckpt):
    """(radar_pred [N,128,256] mmap, z0 [N,4,16,32], zc [N,4,16,32])."""
    z = np.load(os.path.join(ckpt, "latents.npz"))
    return np.load(os.path.join(ckpt, "radar_pred.npy"), mmap_mode="r"), z["z0"], z["zc"]


if __name__ == "__main__":
    main()
