"""Stage 1: radar spectrum -> metric depth (radar_depth). Loss L1 + SSIM + gradient on valid
pixels (no LPIPS). Checkpoint: <ckpt>/radar_depth.pt."""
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
    a = C.parser(__doc__, minutes=22, bs=8, lr=1e-3).parse_args()
    rng = C.setup(a)
    s = D.Split(a.data)
    net = build()["radar_depth"]
    opt = torch.optim.AdamW(net.parameters(), lr=a.lr, weight_decay=a.wd)
    bud = C.Budget(opt, a.minutes, a.lr, a.max_steps)
    tr, va = s.indices("train"), s.indices("val")
    logp = os.path.join(a.ckpt, "stage1.log.jsonl")
    it = D.batches(tr, a.bs, rng)
    net.train()
    acc = []
    while not bud.done():
        idx = next(it)
        x, gt = D.t_radar(s, idx), D.t_depth(s, idx)
        lr = bud.tick()
        loss, parts = depth_loss(net(x), gt)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        acc.append(parts["l1"])
        if bud.step % 25 == 0:
            C.log(logp, {"stage": 1, "step": bud.step, "lr": lr, "loss": float(loss), **parts,
                         "l1_avg25": float(np.mean(acc[-25:])), "elapsed_s": round(bud.elapsed())})
    torch.save(net.state_dict(), os.path.join(a.ckpt, "radar_depth.pt"))
    net.eval()
    with torch.no_grad():
        maes = []
        for i in range(0, len(va), 16):
            idx = va[i:i + 16]
            _, parts = depth_loss(net(D.t_radar(s, idx)), D.t_depth(s, idx))
            maes.append(parts["l1"])
    C.log(logp, {"stage": 1, "done": True, "steps": bud.step, "val_mae_m": float(np.mean(maes)),
                 "train_s": round(bud.elapsed())})


if __name__ == "__main__":
    main()
