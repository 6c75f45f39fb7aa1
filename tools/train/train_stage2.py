"""Stage 2: latent diffusion refiner, the U-Net (x0-residual, config.UNET_X0_RESIDUAL) and the
ControlNet-style rgb_guidance branch trained together; radar_depth and the autoencoder frozen
(cache_conditions.py's z0 = E(gt), z_c = E(radar depth); the frozen decoder only carries the
pixel losses' gradient). The U-Net sees z_c concatenated to z_t at every timestep, as at every
DDIM step of the node. Guidance dropout: per sample, the guidance residuals are zeroed with
probability --p-zero (radar-only diffusion, the path a failed camera takes); the others get RGB
with the paper's smoke augmentation (fog.sample_rgb: real-smoke frames as rendered; clear frames
60 % as is, 30 % synthetic Perlin fog, 10 % occlusion) and a --p-black share of all samples a
black image. The U-Net's conv_out and the guidance's 1x1 output convs start at zero, so training
starts at x0_hat = z_c, the decoded radar depth. Loss: diffusion_common.joint_loss_x0 (latent
MSE of x0_hat against z0 + L1 + SSIM + grad + 0.5 * 3D on D(x0_hat) against gt).
Outputs: <ckpt>/unet.pt, rgb_guidance.pt; manifest stages/stage2.json."""
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import cache_conditions  # noqa: E402
import common as C  # noqa: E402
import data as D  # noqa: E402
import diffusion_common as DC  # noqa: E402
from config import SCHEDULER_CONFIG, build_one  # noqa: E402
from ddim import DDIM  # noqa: E402
from fog import rgb_batch  # noqa: E402


def main():
    ap = C.parser(__doc__, steps=6000, bs=16, lr=1e-3)
    ap.add_argument("--p-zero", type=float, default=0.5)
    ap.add_argument("--p-black", type=float, default=0.05)
    a = ap.parse_args()
    if C.already_done(a, "stage2"):
        return
    C.setup(a)
    s = D.open_split(a)
    _, z0_all, zc_all = cache_conditions.load(a.ckpt)
    unet, guide = build_one("unet"), build_one("rgb_guidance")
    for z in (unet.conv_out, guide.z_mid, guide.z_up2, guide.z_up1):
        torch.nn.init.zeros_(z.weight)
        torch.nn.init.zeros_(z.bias)
    dec = build_one("vae_decoder")
    dec.load_state_dict(C.load_state(a.ckpt, "vae_decoder"))
    dec = DC.frozen(dec)
    sched = DDIM.from_config(SCHEDULER_CONFIG)
    params = list(unet.parameters()) + list(guide.parameters())

    def step(idx, rng):
        z0, zc = torch.from_numpy(z0_all[idx]), torch.from_numpy(zc_all[idx])
        gt, intr = D.t_depth(s, idx), torch.from_numpy(s.intr[idx])
        rgb = rgb_batch(s, idx, rng)
        rgb[torch.from_numpy(rng.random(len(idx)) < a.p_black)] = 0.0
        keep = torch.from_numpy((rng.random(len(idx)) >= a.p_zero).astype(np.float32)).reshape(-1, 1, 1, 1)
        g = [r * keep for r in guide(rgb)]
        return DC.joint_loss_x0(sched, unet, dec, z0, zc, gt, intr, g, rng)

    @torch.no_grad()
    def validate():
        va = s.indices("val")
        vi = va[:: max(1, len(va) // 64)][:64]
        gt, zc = D.t_depth(s, vi), torch.from_numpy(zc_all[vi])
        m = torch.isfinite(gt)
        return {"val_frames": int(len(vi)),
                "val_decoded_radar_mae_m": float((D.denorm_depth(dec(zc)) - torch.nan_to_num(gt)).abs()[m].mean()),
                "val_ddim8_mae_m_zero_guidance": DC.ddim_val(unet, dec, zc, gt, DC.zero_guidance(unet, len(vi))),
                "val_ddim8_mae_m_rgb": DC.ddim_val(unet, dec, zc, gt, list(guide(D.t_rgb(s.rgb[vi])))),
                "val_ddim8_mae_m_blank": DC.ddim_val(unet, dec, zc, gt, list(guide(torch.zeros(len(vi), 3, 128, 256))))}

    C.train(a, "stage2", {"unet": unet, "rgb_guidance": guide}, params, step, ["unet", "rgb_guidance"], validate,
            extra={"frozen": {n: C.weights_sha256(C.load_state(a.ckpt, n))
                              for n in ("radar_depth", "vae_encoder", "vae_decoder")}})


if __name__ == "__main__":
    main()
