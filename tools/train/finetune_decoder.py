"""Decoder fine-tune on the sampler's own latents (v3). The autoencoder's decoder was trained on
E(depth); at inference it decodes what 8 DDIM steps of the frozen U-Net produce, which is close
to E(depth) but not equal, and the difference shows up as pixel-level texture (gradient error).
This stage samples those latents once per train/val frame with the frozen radar_depth cache,
U-Net and rgb_guidance (tools/train/ddim.py, the same 8-step DDIM the diffusion node runs), then
trains only the decoder to map them to the ground-truth depth with the pixel loss of Stage 2
(L1 + SSIM + grad + 0.5 * 3D).

Per frame, --variants samples: variant 0 guided by the RGB of Stage 3's recipe (fog.sample_rgb:
smoky frames as rendered, clear ones 60 % as is, 30 % synthetic fog, 10 % occluded); later
variants radar-only (zero guidance) or, with probability --p-black, guided by a black image, so
every path the node runs is decoded by the same decoder. Each sample has its own seeded noise.

Validation (buildings of data.VAL_BUILDINGS, never trained on): MAE and GE (as
tools/train/evaluate.py computes them) of the decoded variant-0 and variant-1 latents, before
training and every --val-every minutes; the decoder with the lowest validation loss is kept.
Writes <ckpt>/vae_decoder.pt (starts from it; --init DIR copies DIR/vae_decoder.pt first),
<ckpt>/sampled_latents.npz (the cache; delete it after changing the U-Net or guidance) and
<ckpt>/decoder_ft.log.jsonl."""
import os
import shutil
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402
import data as D  # noqa: E402
import diffusion_common as DC  # noqa: E402
from config import SCHEDULER_CONFIG, build  # noqa: E402
from ddim import DDIM  # noqa: E402
from losses import depth_loss  # noqa: E402
from train_stage3 import rgb_batch  # noqa: E402

STEPS = 8


@torch.no_grad()
def sample_latents(s, zc_all, unet, guide, variants, p_black, rng, log, bs=32):
    """[N, variants, 4, h, w] DDIM samples for every frame of the split."""
    sched = DDIM.from_config(SCHEDULER_CONFIG)
    sched.set_timesteps(STEPS)
    out = np.zeros((s.n, variants) + zc_all.shape[1:], np.float32)
    t0 = time.time()
    for i in range(0, s.n, bs):
        idx = np.arange(i, min(i + bs, s.n))
        zc = torch.from_numpy(zc_all[idx])
        for v in range(variants):
            if v == 0:
                g = guide(rgb_batch(s, idx, rng))
            else:
                rgb = torch.zeros((len(idx), 3) + s.rgb.shape[1:3])
                keep = torch.from_numpy((rng.random(len(idx)) < p_black).astype(np.float32))
                g = [r * keep.reshape(-1, 1, 1, 1) for r in guide(rgb)]
            x = torch.from_numpy(rng.standard_normal(zc.shape).astype(np.float32))
            for t in sched.timesteps:
                o = unet(torch.cat([x, zc], 1), torch.full((len(idx),), float(t)), *g)
                x, _ = sched.step(o, int(t), x)
            out[idx, v] = x.numpy()
        if i % (bs * 10) == 0:
            log(f"sampled {i + len(idx)}/{s.n} frames, {time.time() - t0:.0f} s")
    return out


def ge_m(p, g):
    """evaluate.py's gradient error (metres per pixel) of one [H, W] frame; None without gt."""
    m = np.isfinite(g)
    if not m.any():
        return None
    gf = np.where(m, g, p)
    mx, my = m[:, 1:] & m[:, :-1], m[1:, :] & m[:-1, :]
    return float(np.abs(np.diff(p, axis=1) - np.diff(gf, axis=1))[mx].mean()
                 + np.abs(np.diff(p, axis=0) - np.diff(gf, axis=0))[my].mean())


@torch.no_grad()
def validate(dec, s, lat, va, bs=32):
    dec.eval()
    res = {}
    for v in range(min(2, lat.shape[1])):
        loss, mae, ge = [], [], []
        for i in range(0, len(va), bs):
            idx = va[i:i + bs]
            gt = D.t_depth(s, idx)
            pred = D.denorm_depth(dec(torch.from_numpy(lat[idx, v])))
            loss.append(float(depth_loss(pred, gt, torch.from_numpy(s.intr[idx]))[0]) * len(idx))
            for p, g in zip(pred[:, 0].numpy(), gt[:, 0].numpy()):
                m = np.isfinite(g)
                if m.any():
                    mae.append(float(np.abs(p - g)[m].mean()))
                    ge.append(ge_m(p, g))
        res[f"v{v}"] = {"loss": sum(loss) / len(va), "mae": float(np.mean(mae)), "ge": float(np.mean(ge))}
    dec.train()
    return res


def main():
    ap = C.parser(__doc__, minutes=30, bs=16, lr=2e-4)
    ap.add_argument("--init", default="", help="copy <dir>/vae_decoder.pt into --ckpt first")
    ap.add_argument("--variants", type=int, default=3)
    ap.add_argument("--p-black", type=float, default=0.3)
    ap.add_argument("--val-every", type=float, default=4.0, help="minutes between validations")
    a = ap.parse_args()
    rng = C.setup(a)
    logp = os.path.join(a.ckpt, "decoder_ft.log.jsonl")
    log = lambda m: C.log(logp, {"msg": m} if isinstance(m, str) else m)
    if a.init:
        shutil.copy(os.path.join(a.init, "vae_decoder.pt"), os.path.join(a.ckpt, "vae_decoder.pt"))
    s = D.Split(a.data)
    _, zc_all = DC.latent_cache(s, a.ckpt, log=log)
    nets = build()
    unet = DC.frozen(DC.load(nets["unet"], a.ckpt, "unet"))
    guide = DC.frozen(DC.load(nets["rgb_guidance"], a.ckpt, "rgb_guidance"))
    dec = DC.load(nets["vae_decoder"], a.ckpt, "vae_decoder")
    cache = os.path.join(a.ckpt, "sampled_latents.npz")
    if os.path.exists(cache):
        lat = np.load(cache)["latents"]
    else:
        lat = sample_latents(s, zc_all, unet, guide, a.variants, a.p_black, rng, log)
        np.savez(cache, latents=lat)
    tr, va = s.indices("train"), s.indices("val")
    best = validate(dec, s, lat, va)
    log({"step": 0, "val": best})
    best_loss = sum(r["loss"] for r in best.values())
    best_state = {k: v.clone() for k, v in dec.state_dict().items()}
    opt = torch.optim.AdamW(dec.parameters(), lr=a.lr, weight_decay=a.wd)
    bud = C.Budget(opt, a.minutes, a.lr, a.max_steps)
    it = D.batches(tr, a.bs, rng)
    dec.train()
    t_val = time.time()
    while True:
        done = bud.done()
        if done or time.time() - t_val > a.val_every * 60:
            t_val = time.time()
            r = validate(dec, s, lat, va)
            loss = sum(x["loss"] for x in r.values())
            if loss < best_loss:
                best_loss, best_state = loss, {k: v.clone() for k, v in dec.state_dict().items()}
                torch.save(best_state, os.path.join(a.ckpt, "vae_decoder.pt"))
            log({"step": bud.step, "val": r, "best": loss <= best_loss, "elapsed_s": round(bud.elapsed())})
        if done:
            break
        idx = next(it)
        v = torch.from_numpy(rng.integers(0, lat.shape[1], size=len(idx)))
        x = torch.from_numpy(lat[idx])[torch.arange(len(idx)), v]
        lr = bud.tick()
        loss, parts = depth_loss(D.denorm_depth(dec(x)), D.t_depth(s, idx), torch.from_numpy(s.intr[idx]))
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(dec.parameters(), 1.0)
        opt.step()
        if bud.step % 25 == 0:
            log({"step": bud.step, "lr": lr, "loss": float(loss), **parts, "elapsed_s": round(bud.elapsed())})
    torch.save(best_state, os.path.join(a.ckpt, "vae_decoder.pt"))


if __name__ == "__main__":
    main()
