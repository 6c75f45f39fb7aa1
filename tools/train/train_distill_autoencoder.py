"""A cheaper autoencoder distilled from the frozen one, as TAESD is a distilled copy of Stable
Diffusion's VAE: it keeps the frozen autoencoder's latent space, so the U-Net and its distilled
students run on it unchanged. Issue 17: the autoencoder is most of a 1-step refinement's cost.
Structure: config.FAST_AUTOENCODER (the 32x64 level's Block dropped).

The encoder learns the frozen encoder's latents of what the node encodes, Stage-1 depth
(<ckpt>/radar_pred.npy from cache_conditions.py), and of ground truth (half each); the decoder
learns the frozen decoder's depth of the latents the U-Net's outputs lie around: those latents,
perturbed by Gaussian noise of a random scale up to --latent-noise. Targets come from the frozen
teacher only, never from ground truth, so the student is no refiner of its own (the confound
issue 16 named). Loss: latent MSE + depth L1 + gradient L1 (normalised units). Random 8-aligned
crops as train_autoencoder.py.

    python tools/train/from_onnx.py --models models/grade-sim --out TEACHER --only vae_encoder vae_decoder
    python tools/train/train_distill_autoencoder.py --teacher TEACHER --ckpt CK --steps 6000

Outputs <ckpt>/vae_encoder_fast.pt, vae_decoder_fast.pt; manifest stages/autoencoder_fast.json
with the teacher's weight hashes."""
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402
import data as D  # noqa: E402
from config import build_one  # noqa: E402
from train_autoencoder import ae_loss  # noqa: E402

STAGE = "autoencoder_fast"


def main():
    ap = C.parser(__doc__, steps=6000, bs=32, lr=2e-3)
    ap.add_argument("--teacher", required=True, help="directory with the frozen vae_encoder.pt, vae_decoder.pt")
    ap.add_argument("--crop", type=int, nargs=2, default=(64, 128), help="0 0 = whole frames")
    ap.add_argument("--latent-noise", type=float, default=0.3, help="largest std of the decoder inputs' perturbation")
    a = ap.parse_args()
    if C.already_done(a, STAGE):
        return
    C.setup(a)
    s = D.open_split(a)
    radar_pred = np.load(os.path.join(a.ckpt, "radar_pred.npy"), mmap_mode="r")
    if len(radar_pred) != s.n:
        raise SystemExit(f"{a.ckpt}/radar_pred.npy has {len(radar_pred)} frames, {a.data} {s.n}: "
                         "cache_conditions.py on this data first")
    teacher = {n: build_one(n) for n in ("vae_encoder", "vae_decoder")}
    for n, m in teacher.items():
        m.load_state_dict(C.load_state(a.teacher, n))
        m.eval().requires_grad_(False)
    enc, dec = build_one("vae_encoder_fast"), build_one("vae_decoder_fast")
    params = list(enc.parameters()) + list(dec.parameters())

    def stage1(idx):
        return D.norm_depth(torch.from_numpy(np.asarray(radar_pred[idx], np.float32))[:, None])

    def inputs(idx, rng):
        gt = D.norm_depth(D.t_depth(s, idx))
        rd = stage1(idx)
        pick = torch.from_numpy(rng.random(len(idx)) < 0.5)[:, None, None, None]
        return torch.where(pick, rd, gt)

    def step(idx, rng):
        x = inputs(idx, rng)
        if a.crop[0]:
            ch, cw = a.crop
            y0 = 8 * int(rng.integers(0, (128 - ch) // 8 + 1))
            x0 = 8 * int(rng.integers(0, (256 - cw) // 8 + 1))
            x = x[..., y0:y0 + ch, x0:x0 + cw]
        with torch.no_grad():
            z = teacher["vae_encoder"](x)
            scale = torch.from_numpy(rng.random(len(idx)).astype(np.float32))[:, None, None, None]
            z_in = z + a.latent_noise * scale * torch.randn_like(z)
            target = teacher["vae_decoder"](z_in)
        latent = F.mse_loss(enc(x), z)
        depth = ae_loss(dec(z_in), target)
        return latent + depth, {"latent_mse": float(latent.detach()), "depth": float(depth.detach())}

    @torch.no_grad()
    def validate():
        va = s.indices("val")
        e2e, dec_only, lat = [], [], []
        for i in range(0, len(va), 32):
            idx = va[i:i + 32]
            rd = stage1(idx)
            z0 = teacher["vae_encoder"](D.norm_depth(D.t_depth(s, idx)))
            zc = teacher["vae_encoder"](rd)
            z = enc(rd)
            teacher_rd = D.denorm_depth(teacher["vae_decoder"](zc))
            e2e.append(float((D.denorm_depth(dec(z)) - teacher_rd).abs().mean()))
            dec_only.append(float((D.denorm_depth(dec(z0)) - D.denorm_depth(teacher["vae_decoder"](z0))).abs().mean()))
            lat.append(float((z - zc).pow(2).mean()))
        return {"val_mae_m_against_teacher_round_trip_of_radar_depth": float(np.mean(e2e)),
                "val_mae_m_against_teacher_decoder_of_gt_latents": float(np.mean(dec_only)),
                "val_latent_mse_of_radar_depth": float(np.mean(lat))}

    hashes = {n: C.weights_sha256(m.state_dict()) for n, m in teacher.items()}
    C.train(a, STAGE, {"vae_encoder_fast": enc, "vae_decoder_fast": dec}, params, step,
            ["vae_encoder_fast", "vae_decoder_fast"], validate, extra={"teacher_weights_sha256": hashes})


if __name__ == "__main__":
    main()
