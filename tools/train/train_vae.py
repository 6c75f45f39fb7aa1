"""TAESD-architecture depth autoencoder. Input: gt depth normalised to [-1, 1] (0 .. 11.18 m),
NaN filled with 11.18 m (far); half of the samples are low-passed (8x area-downsample + bilinear
upsample) so that the encoder also sees radar-like smooth depth. Loss (unmasked, since the
filled value is a legitimate input the AE must reproduce): L1 + gradient L1 in normalised units,
plus 0.01 * (mean(z^2) - 1)^2 keeping the unscaled latents near unit second moment.
With --radar-pred (cache_radar.py's Stage-1 predictions on the train frames), the inputs are a
third each gt, low-passed gt and the Stage-1 prediction itself, so that D(E(radar depth))
reproduces the refiner's condition. --crop H W trains on random 8-aligned crops (the AE is fully
convolutional) for more samples per second.
Checkpoints: <ckpt>/vae_encoder.pt, <ckpt>/vae_decoder.pt."""
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402
import data as D  # noqa: E402
from config import build  # noqa: E402


def lowpass(x, f=8):
    return F.interpolate(F.avg_pool2d(x, f), scale_factor=float(f), mode="bilinear", align_corners=False)


def ae_loss(rec, x):
    g = lambda t: (t[..., :, 1:] - t[..., :, :-1], t[..., 1:, :] - t[..., :-1, :])
    (rx, ry), (xx, xy) = g(rec), g(x)
    return (rec - x).abs().mean() + (rx - xx).abs().mean() + (ry - xy).abs().mean()


def main():
    ap = C.parser(__doc__, minutes=12, bs=16, lr=2e-3)
    ap.add_argument("--init", default="", help="continue from <dir>/vae_encoder.pt, vae_decoder.pt")
    ap.add_argument("--radar-pred", default="", help="radar_pred_train.npy of cache_radar.py")
    ap.add_argument("--crop", type=int, nargs=2, default=(0, 0))
    ap.add_argument("--save-every", type=float, default=5.0, help="minutes between checkpoints")
    a = ap.parse_args()
    rng = C.setup(a)
    s = D.Split(a.data)
    nets = build()
    enc, dec = nets["vae_encoder"], nets["vae_decoder"]
    if a.init:
        enc.load_state_dict(torch.load(os.path.join(a.init, "vae_encoder.pt")))
        dec.load_state_dict(torch.load(os.path.join(a.init, "vae_decoder.pt")))
    params = list(enc.parameters()) + list(dec.parameters())
    opt = torch.optim.AdamW(params, lr=a.lr, weight_decay=a.wd)
    bud = C.Budget(opt, a.minutes, a.lr, a.max_steps)
    tr, va = s.indices("train"), s.indices("val")
    logp = os.path.join(a.ckpt, "vae.log.jsonl")
    it = D.batches(tr, a.bs, rng)
    rp = np.load(a.radar_pred, mmap_mode="r") if a.radar_pred else None
    import time
    t_save = time.time()
    while not bud.done():
        idx = next(it)
        u = rng.random()
        if rp is not None and u < 1 / 3:
            x = D.norm_depth(torch.from_numpy(np.asarray(rp[idx], np.float32))[:, None])
        else:
            x = D.norm_depth(D.t_depth(s, idx))
            if u < (2 / 3 if rp is not None else 0.5):
                x = lowpass(x)
        if a.crop[0]:
            ch, cw = a.crop
            y0 = 8 * int(rng.integers(0, (128 - ch) // 8 + 1))
            x0_ = 8 * int(rng.integers(0, (256 - cw) // 8 + 1))
            x = x[..., y0:y0 + ch, x0_:x0_ + cw]
        lr = bud.tick()
        z = enc(x)
        rec = dec(z)
        lrec = ae_loss(rec, x)
        loss = lrec + 0.01 * (z.pow(2).mean() - 1) ** 2
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        opt.step()
        if bud.step % 25 == 0:
            C.log(logp, {"stage": "vae", "step": bud.step, "lr": lr, "rec": float(lrec),
                         "z_rms": float(z.pow(2).mean().sqrt()), "elapsed_s": round(bud.elapsed())})
        if time.time() - t_save > a.save_every * 60:
            t_save = time.time()
            torch.save(enc.state_dict(), os.path.join(a.ckpt, "vae_encoder.pt"))
            torch.save(dec.state_dict(), os.path.join(a.ckpt, "vae_decoder.pt"))
    torch.save(enc.state_dict(), os.path.join(a.ckpt, "vae_encoder.pt"))
    torch.save(dec.state_dict(), os.path.join(a.ckpt, "vae_decoder.pt"))
    with torch.no_grad():
        err, errl, errr = [], [], []
        for i in range(0, len(va), 32):
            gt = D.t_depth(s, va[i:i + 32])
            x = D.norm_depth(gt)
            m = torch.isfinite(gt)
            rec = D.denorm_depth(dec(enc(x)))
            err.append(float((rec - torch.nan_to_num(gt))[m].abs().mean()))
            xl = lowpass(x)
            errl.append(float((D.denorm_depth(dec(enc(xl))) - D.denorm_depth(xl)).abs().mean()))
            if rp is not None:
                r = torch.from_numpy(np.asarray(rp[va[i:i + 32]], np.float32))[:, None]
                errr.append(float((D.denorm_depth(dec(enc(D.norm_depth(r)))) - r).abs().mean()))
    C.log(logp, {"stage": "vae", "done": True, "steps": bud.step, "val_rec_mae_m_valid": float(np.mean(err)),
                 "val_rec_mae_m_lowpassed": float(np.mean(errl)),
                 "val_rec_mae_m_radar_pred": float(np.mean(errr)) if errr else None, "train_s": round(bud.elapsed())})


if __name__ == "__main__":
    main()
