"""RGB-only monocular baseline (rgb_depth): clear images -> metric depth, same losses as Stage 1
(L1 + SSIM + gradient, valid pixels). Checkpoint: <ckpt>/rgb_depth.pt."""
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402
import data as D  # noqa: E402
from config import build  # noqa: E402
from losses import depth_loss  # noqa: E402


def main():
    a = C.parser(__doc__, minutes=10, bs=16, lr=2e-3).parse_args()
    rng = C.setup(a)
    s = D.Split(a.data)
    net = build()["rgb_depth"]
    opt = torch.optim.AdamW(net.parameters(), lr=a.lr, weight_decay=a.wd)
    bud = C.Budget(opt, a.minutes, a.lr, a.max_steps)
    tr, va = s.indices("train"), s.indices("val")
    logp = os.path.join(a.ckpt, "rgb_depth.log.jsonl")
    it = D.batches(tr, a.bs, rng)
    net.train()
    while not bud.done():
        idx = next(it)
        x, gt = D.t_rgb(s.clear[idx]), D.t_depth(s, idx)
        if rng.random() < 0.5:  # horizontal flip augmentation (image and depth together)
            x, gt = x.flip(-1), gt.flip(-1)
        lr = bud.tick()
        loss, parts = depth_loss(net(x), gt)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        if bud.step % 25 == 0:
            C.log(logp, {"stage": "rgb_depth", "step": bud.step, "lr": lr, "loss": float(loss), **parts,
                         "elapsed_s": round(bud.elapsed())})
    torch.save(net.state_dict(), os.path.join(a.ckpt, "rgb_depth.pt"))
    net.eval()
    with torch.no_grad():
        maes = [depth_loss(net(D.t_rgb(s.clear[va[i:i + 32]])), D.t_depth(s, va[i:i + 32]))[1]["l1"]
                for i in range(0, len(va), 32)]
    C.log(logp, {"stage": "rgb_depth", "done": True, "steps": bud.step, "val_mae_m_clear": float(np.mean(maes)),
                 "train_s": round(bud.elapsed())})


if __name__ == "__main__":
    main()
