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
    rp_path = os.path.join(ckpt, "radar_pred_train.npy")  # cache_radar.py, if present
    rp = np.load(rp_path, mmap_mode="r") if os.path.exists(rp_path) else None
    z0, zc = [], []
    with torch.no_grad():
        for i in range(0, s.n, 16):
            idx = np.arange(i, min(i + 16, s.n))
            z0.append(enc(D.norm_depth(D.t_depth(s, idx))).numpy())
            r = torch.from_numpy(np.asarray(rp[idx], np.float32))[:, None] if rp is not None else rd(D.t_radar(s, idx))
            zc.append(enc(D.norm_depth(r)).numpy())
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


W_PIX_X0 = 1.0  # x0-residual models: weight of the pixel-space terms vs the latent x0 MSE
P_INFER_T = 0.75  # x0-residual models: share of samples at the sampler's own 8 trailing timesteps


def sample_t(sched, b, rng, steps=8):
    """Training timesteps: P_INFER_T of them from the DDIM schedule actually sampled (8 trailing
    steps), the rest uniform over 0..T-1."""
    ts = sched.set_timesteps(steps).copy()
    t = rng.integers(0, sched.T, size=b)
    pick = rng.random(b) < P_INFER_T
    t[pick] = rng.choice(ts, size=int(pick.sum()))
    return t


def joint_loss_x0(sched, unet, dec, z0, zc, gt, intr, guidance, rng):
    """x0-residual U-Net (models.UNet with alphas_cumprod): latent MSE(x0_hat, z0) + W_PIX_X0 *
    (L1 + SSIM + grad + 0.5 * 3D) on D(x0_hat) against the gt depth, as the paper's decoded-x0
    losses."""
    b = z0.shape[0]
    t = sample_t(sched, b, rng)
    noise = torch.randn_like(z0)
    zt = sched.add_noise(z0, noise, t)
    x0 = unet.forward_x0(torch.cat([zt, zc], 1), torch.from_numpy(t.astype(np.float32)), *guidance)
    l_lat = (x0 - z0).pow(2).mean()
    pred = D.denorm_depth(dec(x0))
    l_pix, parts = depth_loss(pred, gt, intr)
    return l_lat + W_PIX_X0 * l_pix, dict(parts, lat=float(l_lat.detach()))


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
