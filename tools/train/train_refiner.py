"""Control: Stage 1 + a CNN refiner of the diffusion stack's compute (models.Refiner; MACs
within 15 % of 8 U-Net steps + decoder, count_macs.py), trained as long as Stage 2 (same
--steps, --bs, --seed, so the same batches of the same frames) on the frozen Stage-1
predictions (cache_conditions.py) with Stage 2's pixel loss (L1 + SSIM + grad + 0.5 * 3D
against gt). If the diffusion stack does not beat it, the gain is compute, not diffusion.
Output: <ckpt>/refiner.pt; manifest stages/refiner.json."""
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import cache_conditions  # noqa: E402
import common as C  # noqa: E402
import data as D  # noqa: E402
from config import build_one  # noqa: E402
from losses import depth_loss  # noqa: E402


def main():
    a = C.parser(__doc__, steps=6000, bs=16, lr=1e-3).parse_args()
    if C.already_done(a, "refiner"):
        return
    C.setup(a)
    s = D.open_split(a)
    rp, _, _ = cache_conditions.load(a.ckpt)
    net = build_one("refiner")
    radar = lambda idx: torch.from_numpy(np.asarray(rp[idx], np.float32))[:, None]

    def step(idx, rng):
        return depth_loss(net(radar(idx)), D.t_depth(s, idx), torch.from_numpy(s.intr[idx]))

    @torch.no_grad()
    def validate():
        va = s.indices("val")
        err, err_in = [], []
        for i in range(0, len(va), 16):
            idx = va[i:i + 16]
            r, gt = radar(idx), D.t_depth(s, idx)
            m = torch.isfinite(gt)
            err.append(float((net(r) - torch.nan_to_num(gt)).abs()[m].mean()))
            err_in.append(float((r - torch.nan_to_num(gt)).abs()[m].mean()))
        return {"val_mae_m": float(np.mean(err)), "val_radar_depth_mae_m": float(np.mean(err_in))}

    C.train(a, "refiner", {"refiner": net}, list(net.parameters()), step, ["refiner"], validate,
            extra={"frozen": cache_conditions.inputs(a.ckpt)})


if __name__ == "__main__":
    main()
