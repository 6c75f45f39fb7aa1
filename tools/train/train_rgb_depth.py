"""Control: the RGB-only monocular model (rgb_depth, the paper's CaFNet-style control), trained
with the same smoke augmentation as the guidance branch (fog.sample_rgb) and Stage 1's loss
(L1 + SSIM + gradient, valid pixels), plus horizontal flips. Output: <ckpt>/rgb_depth.pt;
manifest stages/rgb_depth.json."""
import os
import sys


sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402
import data as D  # noqa: E402
from config import build_one  # noqa: E402
from fog import rgb_batch  # noqa: E402
from losses import depth_loss  # noqa: E402


def main():
    a = C.parser(__doc__, steps=6000, bs=16, lr=2e-3).parse_args()
    if C.already_done(a, "rgb_depth"):
        return
    C.setup(a)
    s = D.open_split(a)
    net = build_one("rgb_depth")

    def step(idx, rng):
        x, gt = rgb_batch(s, idx, rng), D.t_depth(s, idx)
        if rng.random() < 0.5:  # horizontal flip (image and depth together)
            x, gt = x.flip(-1), gt.flip(-1)
        return depth_loss(net(x), gt)

    def validate():
        va = s.indices("val")

        def mae(imgs):
            return D.batched_mae(lambda s, idx: net(D.t_rgb(imgs[idx])), s, va, batch=32)
        return {"val_mae_m_clear": mae(s.clear), "val_mae_m_camera": mae(s.rgb)}

    C.train(a, "rgb_depth", {"rgb_depth": net}, list(net.parameters()), step, ["rgb_depth"], validate)


if __name__ == "__main__":
    main()
