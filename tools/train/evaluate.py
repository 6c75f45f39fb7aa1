"""Held-out evaluation of the SHIPPED ONNX models (onnxruntime, CPU) on a dataset directory.

    python tools/train/evaluate.py --data /work/data/test --models models/grade-sim [--limit N]

Per frame (valid gt pixels only, NaN = invalid):
  MAE (m), AbsRel = mean |p - g| / g, SSIM (skimage, 7x7 Gaussian-free windows, data_range
  11.18 m, gt invalid pixels filled with the prediction, mean over valid pixels), gradient error
  GE = mean |dx p - dx g| + mean |dy p - dy g| over pixel pairs with both gt valid (m / pixel).
Methods: radar_depth (Stage 1); radar-only diffusion (zero guidance); full pipeline with the
camera's (smoky) rgb.npy; full pipeline with a blank (all-zero) image; rgb_depth baseline on
rgb.npy. Diffusion: 8-step DDIM from scheduler_config.json (tools/train/ddim.py), initial noise
seeded per frame (numpy default_rng(seed + frame index)), the same noise for every method.
Conditions by the smoke IR reading: clear < 500, light < 2000, medium < 4000, heavy >= 4000.
Prints a JSON summary and writes it to --out."""
import argparse
import json
import os
import sys
import time

import numpy as np
import onnxruntime as ort
from skimage.metrics import structural_similarity

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ddim import DDIM  # noqa: E402

METHODS = ["radar_depth", "diffusion_radar_only", "full_rgb", "full_blank", "rgb_depth"]


def cond_of(ir):
    return "clear" if ir < 500 else "light" if ir < 2000 else "medium" if ir < 4000 else "heavy"


def metrics(p, g, max_m):
    m = np.isfinite(g)
    if m.sum() == 0:
        return None
    gf = np.where(m, g, p)
    e = np.abs(p - gf)
    mae = float(e[m].mean())
    absrel = float((e[m] / np.maximum(g[m], 1e-3)).mean())
    _, smap = structural_similarity(gf, p, data_range=max_m, full=True, win_size=7)
    ssim = float(smap[m].mean())
    mx, my = m[:, 1:] & m[:, :-1], m[1:, :] & m[:-1, :]
    ge = float(np.abs(np.diff(p, axis=1) - np.diff(gf, axis=1))[mx].mean()
               + np.abs(np.diff(p, axis=0) - np.diff(gf, axis=0))[my].mean())
    return dict(mae=mae, absrel=absrel, ssim=ssim, ge=ge)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="/work/data/test")
    ap.add_argument("--models", default="models/grade-sim")
    ap.add_argument("--limit", type=int, default=0)
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default="")
    a = ap.parse_args()
    so = ort.SessionOptions()
    so.intra_op_num_threads = a.threads
    so.inter_op_num_threads = 1
    S = {n: ort.InferenceSession(os.path.join(a.models, f"{n}.onnx"), so, providers=["CPUExecutionProvider"])
         for n in ["radar_depth", "vae_encoder", "vae_decoder", "unet", "rgb_guidance", "rgb_depth"]}
    norm = json.load(open(os.path.join(a.models, "depth_normalization.json")))
    lo, hi = norm["min_m"], norm["max_m"]
    sched = DDIM.from_config(os.path.join(a.models, "scheduler_config.json"))
    gnames = [o.name for o in S["rgb_guidance"].get_outputs()]
    ushapes = {i.name: i.shape for i in S["unet"].get_inputs()}
    zero_g = {n: np.zeros(ushapes[n], np.float32) for n in gnames}

    L = lambda n: np.load(os.path.join(a.data, n), mmap_mode="r")
    radar, rgb, depth, smoke = L("radar.npy"), L("rgb.npy"), L("depth.npy"), L("smoke.npy")
    N = len(depth) if not a.limit else min(a.limit, len(depth))
    frames = np.arange(N) if not a.limit else np.linspace(0, len(depth) - 1, N).astype(int)

    def diffuse(zc, g, noise):
        sched.set_timesteps(a.steps)
        x = noise
        for t in sched.timesteps:
            feeds = {"sample": np.concatenate([x, zc], 1), "timestep": np.array([t], np.float32), **g}
            out = S["unet"].run(["model_output"], feeds)[0]
            x, _ = sched.step(out, int(t), x)
        d = S["vae_decoder"].run(["depth"], {"latent": x.astype(np.float32)})[0]
        return ((d + 1) * 0.5 * (hi - lo) + lo)[0, 0]

    per = {m: {} for m in METHODS}
    t0 = time.time()
    for k, i in enumerate(frames):
        g = np.asarray(depth[i], np.float32)
        c = cond_of(float(smoke[i, 0]))
        sp = np.asarray(radar[i], np.float32)[None]
        dr = S["radar_depth"].run(["depth"], {"spectrum": sp})[0]
        zc = S["vae_encoder"].run(["latent"], {"depth": ((np.clip(dr, lo, hi) - lo) / (hi - lo) * 2 - 1).astype(np.float32)})[0]
        noise = np.random.default_rng(a.seed + int(i)).standard_normal((1,) + tuple(zc.shape[1:])).astype(np.float32)
        img = (np.asarray(rgb[i], np.float32) / 255.0).transpose(2, 0, 1)[None].copy()
        g_rgb = dict(zip(gnames, S["rgb_guidance"].run(gnames, {"rgb": img})))
        g_blank = dict(zip(gnames, S["rgb_guidance"].run(gnames, {"rgb": np.zeros_like(img)})))
        preds = {"radar_depth": dr[0, 0],
                 "diffusion_radar_only": diffuse(zc, zero_g, noise),
                 "full_rgb": diffuse(zc, g_rgb, noise),
                 "full_blank": diffuse(zc, g_blank, noise),
                 "rgb_depth": S["rgb_depth"].run(["depth"], {"rgb": img})[0][0, 0]}
        for m, p in preds.items():
            r = metrics(p.astype(np.float64), g.astype(np.float64), hi)
            if r is not None:
                per[m].setdefault(c, []).append(r)
        if k % 100 == 0:
            print(f"{k}/{N} frames, {time.time() - t0:.0f} s", file=sys.stderr, flush=True)
    summary = {"data": a.data, "models": a.models, "frames": int(N), "ddim_steps": a.steps, "seed": a.seed}
    for m in METHODS:
        summary[m] = {}
        allr = [r for rs in per[m].values() for r in rs]
        for c, rs in list(per[m].items()) + [("all", allr)]:
            summary[m][c] = {"n": len(rs), **{key: round(float(np.mean([r[key] for r in rs])), 4)
                                              for key in ("mae", "absrel", "ssim", "ge")}}
        summary[m] = dict(sorted(summary[m].items(), key=lambda kv: ["clear", "light", "medium", "heavy", "all"].index(kv[0])))
    summary["eval_s"] = round(time.time() - t0, 1)
    js = json.dumps(summary, indent=1)
    print(js)
    if a.out:
        with open(a.out, "w") as f:
            f.write(js + "\n")


if __name__ == "__main__":
    main()
