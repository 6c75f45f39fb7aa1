"""The depth autoencoder (TAESD architecture), trained once on ground truth and then frozen for
everything after it (the paper keeps its decoder frozen; v3's decoder fine-tuned on sampler
outputs made the decoder a refiner of its own and confounded the diffusion gain).
Input: gt depth normalised to [-1, 1] (0 .. 11.18 m), NaN filled with 11.18 m (far); half of
the samples low-passed (8x area-downsample + bilinear upsample: still ground truth, but as smooth
as radar depth, so that E(radar depth) lands in a latent region the encoder has seen). Loss
(unmasked: the filled value is a legitimate input): L1 + gradient L1 in normalised units, plus
0.01 * (mean(z^2) - 1)^2 keeping the unscaled latents near unit second moment. --crop H W
trains on random 8-aligned crops (fully convolutional) for more samples per second.
Outputs: <ckpt>/vae_encoder.pt, vae_decoder.pt; manifest stages/autoencoder.json."""
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402
import data as D  # noqa: E402
from config import build_one  # noqa: E402


def lowpass(x, f=8):
    return F.interpolate(F.avg_pool2d(x, f), scale_factor=float(f), mode="bilinear", align_corners=False)


def ae_loss(rec, x):
    g = lambda t: (t[..., :, 1:] - t[..., :, :-1], t[..., 1:, :] - t[..., :-1, :])
    (rx, ry), (xx, xy) = g(rec), g(x)
    return (rec - x).abs().mean() + (rx - xx).abs().mean() + (ry - xy).abs().mean()


def main():
    ap = C.parser(__doc__, steps=4000, bs=32, lr=2e-3)
    ap.add_argument("--crop", type=int, nargs=2, default=(64, 128), help="0 0 = whole frames")
    a = ap.parse_args()
    if C.already_done(a, "autoencoder"):
        return
    C.setup(a)
    s = D.open_split(a)
    enc, dec = build_one("vae_encoder"), build_one("vae_decoder")
    params = list(enc.parameters()) + list(dec.parameters())

    def step(idx, rng):
        x = D.norm_depth(D.t_depth(s, idx))
        if rng.random() < 0.5:
            x = lowpass(x)
        if a.crop[0]:
            ch, cw = a.crop
            y0 = 8 * int(rng.integers(0, (128 - ch) // 8 + 1))
            x0 = 8 * int(rng.integers(0, (256 - cw) // 8 + 1))
            x = x[..., y0:y0 + ch, x0:x0 + cw]
        z = enc(x)
        rec = ae_loss(dec(z), x)
        return rec + 0.01 * (z.pow(2).mean() - 1) ** 2, {"rec": float(rec.detach()), "z_rms": float(z.detach().pow(2).mean().sqrt())}

    @torch.no_grad()
    def validate():
        va = s.indices("val")
        err, errl = [], []
        for i in range(0, len(va), 32):
            gt = D.t_depth(s, va[i:i + 32])
            x = D.norm_depth(gt)
            m = torch.isfinite(gt)
            err.append(float((D.denorm_depth(dec(enc(x))) - torch.nan_to_num(gt))[m].abs().mean()))
            xl = lowpass(x)
            errl.append(float((D.denorm_depth(dec(enc(xl))) - D.denorm_depth(xl)).abs().mean()))
        return {"val_rec_mae_m_valid": float(np.mean(err)), "val_rec_mae_m_lowpassed": float(np.mean(errl))}

    C.train(a, "autoencoder", {"vae_encoder": enc, "vae_decoder": dec}, params, step,
            ["vae_encoder", "vae_decoder"], validate)


if __name__ == "__main__":
    main()
