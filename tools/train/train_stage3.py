"""Stage 3: ControlNet-style RGB guidance (rgb_guidance). Everything else frozen; only the
pixel-space encoder and its zero-initialised 1x1 output convs train. RGB per sample as in the
paper (fog.sample_rgb): real-smoke frames as rendered; clear frames 60 % unmodified, 30 %
synthetic Perlin fog, 10 % full occlusion; with --p-black, that share of all samples gets a
black (all-zero) image, so a blank camera learns to withdraw. Loss as Stage 2 (joint_loss_x0 for
the x0-residual U-Net). Checkpoint: <ckpt>/rgb_guidance.pt."""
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
from fog import sample_rgb  # noqa: E402


def rgb_batch(s, idx, rng):
    out = [sample_rgb(s.rgb[i], s.clear[i], s.depth[i], float(s.smoke[i, 0]), rng) for i in idx]
    return torch.from_numpy(np.stack(out)).permute(0, 3, 1, 2).contiguous()


def main():
    ap = C.parser(__doc__, minutes=15, bs=16, lr=1e-3)
    ap.add_argument("--p-black", type=float, default=0.0)
    ap.add_argument("--save-every", type=float, default=5.0, help="minutes between checkpoints")
    a = ap.parse_args()
    import time
    t_save = time.time()
    rng = C.setup(a)
    logp = os.path.join(a.ckpt, "stage3.log.jsonl")
    s = D.Split(a.data)
    z0_all, zc_all = DC.latent_cache(s, a.ckpt)
    nets = build()
    guide = nets["rgb_guidance"]
    unet = DC.frozen(DC.load(nets["unet"], a.ckpt, "unet"))
    dec = DC.frozen(DC.load(nets["vae_decoder"], a.ckpt, "vae_decoder"))
    sched = DDIM.from_config(SCHEDULER_CONFIG)
    opt = torch.optim.AdamW(guide.parameters(), lr=a.lr, weight_decay=a.wd)
    bud = C.Budget(opt, a.minutes, a.lr, a.max_steps)
    tr, va = s.indices("train"), s.indices("val")
    it = D.batches(tr, a.bs, rng)
    guide.train()
    while not bud.done():
        idx = next(it)
        z0, zc = torch.from_numpy(z0_all[idx]), torch.from_numpy(zc_all[idx])
        gt, intr = D.t_depth(s, idx), torch.from_numpy(s.intr[idx])
        rgb = rgb_batch(s, idx, rng)
        if a.p_black:
            rgb[torch.from_numpy(rng.random(len(idx)) < a.p_black)] = 0.0
        lr = bud.tick()
        loss_fn = DC.joint_loss_x0 if unet.x0_residual else DC.joint_loss
        loss, parts = loss_fn(sched, unet, dec, z0, zc, gt, intr, list(guide(rgb)), rng)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(guide.parameters(), 1.0)
        opt.step()
        if bud.step % 25 == 0:
            C.log(logp, {"stage": 3, "step": bud.step, "lr": lr, "loss": float(loss), **parts,
                         "elapsed_s": round(bud.elapsed())})
        if time.time() - t_save > a.save_every * 60:
            t_save = time.time()
            torch.save(guide.state_dict(), os.path.join(a.ckpt, "rgb_guidance.pt"))
    torch.save(guide.state_dict(), os.path.join(a.ckpt, "rgb_guidance.pt"))
    guide.eval()
    vi = va[:: max(1, len(va) // 64)][:64]
    gt = D.t_depth(s, vi)
    zc = torch.from_numpy(zc_all[vi])
    with torch.no_grad():
        g_real = list(guide(D.t_rgb(s.rgb[vi])))
        g_blank = list(guide(torch.zeros(len(vi), 3, 128, 256)))
    rec = {"stage": 3, "done": True, "steps": bud.step, "train_s": round(bud.elapsed()),
           "val64_ddim8_mae_m_zero_guidance": DC.ddim_val(unet, dec, zc, gt, DC.zero_guidance(unet, len(vi))),
           "val64_ddim8_mae_m_rgb": DC.ddim_val(unet, dec, zc, gt, g_real),
           "val64_ddim8_mae_m_blank": DC.ddim_val(unet, dec, zc, gt, g_blank)}
    C.log(logp, rec)


if __name__ == "__main__":
    main()
