"""Stage-2 pieces: frozen modules, the joint latent + pixel loss, DDIM validation."""
import numpy as np
import torch

import data as D
from config import SCHEDULER_CONFIG
from ddim import DDIM
from losses import depth_loss


def frozen(net):
    net.eval()
    for p in net.parameters():
        p.requires_grad_(False)
    return net


def zero_guidance(unet, b):
    return [torch.zeros((b,) + tuple(s[1:])) for _, s in unet.guidance_shapes()]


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
