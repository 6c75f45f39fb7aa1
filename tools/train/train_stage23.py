"""Stages 2 + 3 trained together (x0-residual U-Net, config.UNET_X0_RESIDUAL): unet and
rgb_guidance in one run, radar_depth and the autoencoder frozen. Per sample, guidance is dropped
(all-zero residuals = radar-only diffusion) with probability --p-zero, so the radar-only path is
trained on that share of the samples (ControlNet-style condition dropout); the rest get RGB as in
Stage 3 (fog.sample_rgb: real-smoke frames as rendered; clear frames 60 % as is, 30 % synthetic
Perlin fog, 10 % occlusion), and a --p-black share of all samples a black image.
Loss: diffusion_common.joint_loss_x0 (latent MSE of x0_hat = z_c + f against z0 + L1 + SSIM +
grad + 0.5 * 3D on D(x0_hat) against gt). --init loads an earlier unet.pt / rgb_guidance.pt as
the starting point of the body (the U-Net's conv_out and the guidance's 1x1 output convs are
zeroed, so training starts at x0_hat = z_c, i.e. the decoded radar latent).
Checkpoints: <ckpt>/unet.pt, <ckpt>/rgb_guidance.pt (also every --save-every minutes)."""
import os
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
from train_stage3 import rgb_batch  # noqa: E402


def main():
    ap = C.parser(__doc__, minutes=50, bs=16, lr=1e-3)
    ap.add_argument("--init", default="", help="initialise the bodies from <dir>/unet.pt, rgb_guidance.pt")
    ap.add_argument("--p-zero", type=float, default=0.5)
    ap.add_argument("--p-black", type=float, default=0.05)
    ap.add_argument("--save-every", type=float, default=5.0, help="minutes between checkpoints")
    a = ap.parse_args()
    rng = C.setup(a)
    logp = os.path.join(a.ckpt, "stage23.log.jsonl")
    s = D.Split(a.data)
    z0_all, zc_all = DC.latent_cache(s, a.ckpt, log=lambda m: C.log(logp, {"msg": m}))
    nets = build()
    unet, guide = nets["unet"], nets["rgb_guidance"]
    assert unet.x0_residual
    if a.init:
        DC.load(unet, a.init, "unet")
        DC.load(guide, a.init, "rgb_guidance")
    for z in (unet.conv_out, guide.z_mid, guide.z_up2, guide.z_up1):
        torch.nn.init.zeros_(z.weight)
        torch.nn.init.zeros_(z.bias)
    dec = DC.frozen(DC.load(nets["vae_decoder"], a.ckpt, "vae_decoder"))
    sched = DDIM.from_config(SCHEDULER_CONFIG)
    params = list(unet.parameters()) + list(guide.parameters())
    opt = torch.optim.AdamW(params, lr=a.lr, weight_decay=a.wd)
    bud = C.Budget(opt, a.minutes, a.lr, a.max_steps)
    tr, va = s.indices("train"), s.indices("val")
    it = D.batches(tr, a.bs, rng)
    unet.train()
    guide.train()
    save = lambda: (torch.save(unet.state_dict(), os.path.join(a.ckpt, "unet.pt")),
                    torch.save(guide.state_dict(), os.path.join(a.ckpt, "rgb_guidance.pt")))
    t_save = time.time()
    while not bud.done():
        idx = next(it)
        z0, zc = torch.from_numpy(z0_all[idx]), torch.from_numpy(zc_all[idx])
        gt, intr = D.t_depth(s, idx), torch.from_numpy(s.intr[idx])
        rgb = rgb_batch(s, idx, rng)
        rgb[torch.from_numpy(rng.random(len(idx)) < a.p_black)] = 0.0
        keep = torch.from_numpy((rng.random(len(idx)) >= a.p_zero).astype(np.float32)).reshape(-1, 1, 1, 1)
        g = [r * keep for r in guide(rgb)]
        lr = bud.tick()
        loss, parts = DC.joint_loss_x0(sched, unet, dec, z0, zc, gt, intr, g, rng)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        opt.step()
        if bud.step % 25 == 0:
            C.log(logp, {"stage": 23, "step": bud.step, "lr": lr, "loss": float(loss), **parts,
                         "elapsed_s": round(bud.elapsed())})
        if time.time() - t_save > a.save_every * 60:
            t_save = time.time()
            save()
    save()
    unet.eval()
    guide.eval()
    vi = va[:: max(1, len(va) // 64)][:64]
    gt = D.t_depth(s, vi)
    zc = torch.from_numpy(zc_all[vi])
    with torch.no_grad():
        m = torch.isfinite(gt)
        mae_zc = float((D.denorm_depth(dec(zc)) - torch.nan_to_num(gt)).abs()[m].mean())
        g_real = list(guide(D.t_rgb(s.rgb[vi])))
        g_blank = list(guide(torch.zeros(len(vi), 3, 128, 256)))
    C.log(logp, {"stage": 23, "done": True, "steps": bud.step, "train_s": round(bud.elapsed()),
                 "val64_decoded_radar_latent_mae_m": mae_zc,
                 "val64_ddim8_mae_m_zero_guidance": DC.ddim_val(unet, dec, zc, gt, DC.zero_guidance(unet, len(vi))),
                 "val64_ddim8_mae_m_rgb": DC.ddim_val(unet, dec, zc, gt, g_real),
                 "val64_ddim8_mae_m_blank": DC.ddim_val(unet, dec, zc, gt, g_blank)})


if __name__ == "__main__":
    main()
