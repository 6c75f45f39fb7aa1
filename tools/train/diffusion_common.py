"""Shared Stage-2/3 pieces: latent cache, frozen modules, the joint latent + pixel loss, DDIM
validation."""
import os

import numpy as np
import torch

import data as D
from config import SCHEDULER_CONFIG, build
from ddim import DDIM
from losses import depth_loss

W_PIX = 0.2  # weight of the pixel-space terms (L1 + SSIM + grad + 0.5 * 3D) vs the v-MSE


def load(net, ckpt, name):
    net.load_state_dict(torch.load(os.path.join(ckpt, f"{name}.pt"), map_location="cpu"))
    return net


def latent_cache(s, ckpt, log=print):
    """z0 = E(norm(gt)) and z_c = E(norm(radar_depth(spectrum))) for every frame of the split,
    computed once with the frozen Stage-1 model and encoder, cached in <ckpt>/latents_train.npz."""
    p = os.path.join(ckpt, "latents_train.npz")
    if os.path.exists(p):
        z = np.load(p)
        return z["z0"], z["zc"]
    nets = build()
    rd = load(nets["radar_depth"], ckpt, "radar_depth").eval()
    enc = load(nets["vae_encoder"], ckpt, "vae_encoder").eval()
    z0, zc = [], []
    with torch.no_grad():
        for i in range(0, s.n, 16):
            idx = np.arange(i, min(i + 16, s.n))
            z0.append(enc(D.norm_depth(D.t_depth(s, idx))).numpy())
            zc.append(enc(D.norm_depth(rd(D.t_radar(s, idx)))).numpy())
            if i % 400 == 0:
                log(f"latent cache {i}/{s.n}")
    z0, zc = np.concatenate(z0), np.concatenate(zc)
    np.savez(p, z0=z0, zc=zc)
    return z0, zc


def frozen(net):
    net.eval()
    for p in net.parameters():
        p.requires_grad_(False)
    return net


def zero_guidance(unet, b):
    return [torch.zeros((b,) + tuple(s[1:])) for _, s in unet.guidance_shapes()]


def joint_loss(sched, unet, dec, z0, zc, gt, intr, guidance, rng):
    b = z0.shape[0]
    t = rng.integers(0, sched.T, size=b)
    noise = torch.randn_like(z0)
    zt = sched.add_noise(z0, noise, t)
    out = unet(torch.cat([zt, zc], 1), torch.from_numpy(t.astype(np.float32)), *guidance)
    l_den = (out - sched.target(z0, noise, t)).pow(2).mean()
    x0 = sched.pred_x0(out, zt, t)
    pred = D.denorm_depth(dec(x0))
    l_pix, parts = depth_loss(pred, gt, intr)
    return l_den + W_PIX * l_pix, dict(parts, den=float(l_den.detach()))


@torch.no_grad()
def ddim_val(unet, dec, zc, gt, guidance, steps=8, seed=0):
    sched = DDIM.from_config(SCHEDULER_CONFIG)
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(zc.shape, generator=g)
    sched.set_timesteps(steps)
    for t in sched.timesteps:
        out = unet(torch.cat([x, zc], 1), torch.full((zc.shape[0],), float(t)), *guidance)
        x, _ = sched.step(out, int(t), x)
    pred = D.denorm_depth(dec(x))
    m = torch.isfinite(gt)
    return float((pred - torch.nan_to_num(gt)).abs()[m].mean())
