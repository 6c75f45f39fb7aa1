"""The refiner's validation MAE by DDIM step count, undistilled: the U-Net (x0-residual) run at
1, 2, 4 and 8 trailing steps on the validation frames Stage 2 validates on (64 frames of
--val-buildings), radar-only (zero guidance) and guided by the clear image, beside decoding
z_c with no U-Net. What a distilled few-step student (train_distill.py) must beat is this
table's row at its own step count.

    python tools/train/steps_sweep.py --ckpt CK [--unet unet_2step]
"""
import argparse
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import cache_conditions  # noqa: E402
import common as C  # noqa: E402
import data as D  # noqa: E402
import diffusion_common as DC  # noqa: E402
from config import build_one  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="/work/data/train")
    ap.add_argument("--ckpt", required=True)
    ap.add_argument("--unet", default="unet", help="the U-Net's checkpoint name in --ckpt")
    ap.add_argument("--val-buildings", type=int, nargs="+", default=[27, 28, 29])
    ap.add_argument("--steps", type=int, nargs="+", default=[1, 2, 4, 8])
    a = ap.parse_args()
    torch.set_num_threads(1)
    s = D.open_split(a)
    _, _, zc_all = cache_conditions.load(a.ckpt)
    unet, guide, dec = build_one("unet"), build_one("rgb_guidance"), build_one("vae_decoder")
    for name, net in ((a.unet, unet), ("rgb_guidance", guide), ("vae_decoder", dec)):
        net.load_state_dict(C.load_state(a.ckpt, name))
        net.eval()
    va = s.indices("val")
    vi = va[:: max(1, len(va) // 64)][:64]
    gt, zc = D.t_depth(s, vi), torch.from_numpy(zc_all[vi])
    with torch.no_grad():
        zero, rgb = DC.zero_guidance(unet, len(vi)), list(guide(D.t_rgb(s.clear[vi])))
        m = torch.isfinite(gt)
        print(f"{len(vi)} validation frames; D(z_c), no U-Net: "
              f"{float((D.denorm_depth(dec(zc)) - torch.nan_to_num(gt)).abs()[m].mean()):.4f} m\n")
        print(f"| {a.unet}: DDIM steps | MAE radar-only (m) | MAE clear-image guidance (m) |\n|---:|---:|---:|")
        for n in a.steps:
            print(f"| {n} | {DC.ddim_val(unet, dec, zc, gt, zero, steps=n):.4f} | "
                  f"{DC.ddim_val(unet, dec, zc, gt, rgb, steps=n):.4f} |")


if __name__ == "__main__":
    main()
