"""Stage 2: latent diffusion refinement conditioned on the radar latent z_c (unet). radar_depth
and the autoencoder are frozen; guidance inputs are zeros (radar-only diffusion). Loss: v-MSE +
0.2 * (L1 + SSIM + grad + 0.5 * 3D back-projection) on D(x0_hat). Checkpoint: <ckpt>/unet.pt.
With the x0-residual U-Net (config.UNET_X0_RESIDUAL): x0_hat = z_c + f, loss
diffusion_common.joint_loss_x0 (latent x0 MSE + pixel terms on D(x0_hat), timesteps mostly the
sampler's own); --init loads an earlier unet.pt for the body and zeroes conv_out (f = 0 at start)."""
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402
import data as D  # noqa: E402
import diffusion_common as DC  # noqa: E402
from config import SCHEDULER_CONFIG, build  # noqa: E402
from ddim import DDIM  # noqa: E402


def main():
    ap = C.parser(__doc__, minutes=22, bs=16, lr=1e-3)
    ap.add_argument("--init", default="", help="initialise the body from <dir>/unet.pt")
    ap.add_argument("--save-every", type=float, default=5.0, help="minutes between checkpoints")
    a = ap.parse_args()
    import time
    rng = C.setup(a)
    logp = os.path.join(a.ckpt, "stage2.log.jsonl")
    s = D.Split(a.data)
    z0_all, zc_all = DC.latent_cache(s, a.ckpt, log=lambda m: C.log(logp, {"msg": m}))
    nets = build()
    unet = nets["unet"]
    if a.init:
        DC.load(unet, a.init, "unet")
    if unet.x0_residual:
        torch.nn.init.zeros_(unet.conv_out.weight)
        torch.nn.init.zeros_(unet.conv_out.bias)
    loss_fn = DC.joint_loss_x0 if unet.x0_residual else DC.joint_loss
    t_save = time.time()
    dec = DC.frozen(DC.load(nets["vae_decoder"], a.ckpt, "vae_decoder"))
    sched = DDIM.from_config(SCHEDULER_CONFIG)
    opt = torch.optim.AdamW(unet.parameters(), lr=a.lr, weight_decay=a.wd)
    bud = C.Budget(opt, a.minutes, a.lr, a.max_steps)
    tr, va = s.indices("train"), s.indices("val")
    it = D.batches(tr, a.bs, rng)
    unet.train()
    while not bud.done():
        idx = next(it)
        z0, zc = torch.from_numpy(z0_all[idx]), torch.from_numpy(zc_all[idx])
        gt, intr = D.t_depth(s, idx), torch.from_numpy(s.intr[idx])
        lr = bud.tick()
        loss, parts = loss_fn(sched, unet, dec, z0, zc, gt, intr, DC.zero_guidance(unet, len(idx)), rng)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(unet.parameters(), 1.0)
        opt.step()
        if bud.step % 25 == 0:
            C.log(logp, {"stage": 2, "step": bud.step, "lr": lr, "loss": float(loss), **parts,
                         "elapsed_s": round(bud.elapsed())})
        if time.time() - t_save > a.save_every * 60:
            t_save = time.time()
            torch.save(unet.state_dict(), os.path.join(a.ckpt, "unet.pt"))
    torch.save(unet.state_dict(), os.path.join(a.ckpt, "unet.pt"))
    unet.eval()
    vi = va[:: max(1, len(va) // 64)][:64]
    gt = D.t_depth(s, vi)
    zc = torch.from_numpy(zc_all[vi])
    mae = DC.ddim_val(unet, dec, zc, gt, DC.zero_guidance(unet, len(vi)))
    with torch.no_grad():
        m = torch.isfinite(gt)
        mae_zc = float((D.denorm_depth(dec(zc)) - torch.nan_to_num(gt)).abs()[m].mean())
    C.log(logp, {"stage": 2, "done": True, "steps": bud.step, "val64_ddim8_mae_m": mae,
                 "val64_decoded_radar_latent_mae_m": mae_zc, "train_s": round(bud.elapsed())})


if __name__ == "__main__":
    main()
