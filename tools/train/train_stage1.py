"""Stage 1: radar spectrum -> metric depth (radar_depth). Loss L1 + SSIM + gradient on valid
pixels (no LPIPS). Output: <ckpt>/radar_depth.pt; manifest <ckpt>/stages/stage1.json.
Resumable (common.train): rerun the same command after an interruption."""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402
import data as D  # noqa: E402
from config import build_one, parse_overrides  # noqa: E402
from losses import depth_loss  # noqa: E402


def main():
    ap = C.parser(__doc__, steps=6000, bs=8, lr=1e-3)
    ap.add_argument("--arch", nargs="+", default=[], metavar="KEY=VALUE",
                    help="override config.V4's radar_depth structure, e.g. d=192 heads=6 (headroom "
                         "experiments; the manifest records it; export.py builds only config.V4's)")
    a = ap.parse_args()
    if C.already_done(a, "stage1"):
        return
    C.setup(a)
    s = D.open_split(a)
    net = build_one("radar_depth", **parse_overrides(a.arch))

    def step(idx, rng):
        return depth_loss(net(D.t_radar(s, idx)), D.t_depth(s, idx))

    def validate():
        va = s.indices("val")
        mae = D.batched_mae(lambda s, idx: net(D.t_radar(s, idx)), s, va)
        return {"val_mae_m": mae, "val_frames": int(len(va))}

    C.train(a, "stage1", {"radar_depth": net}, list(net.parameters()), step, ["radar_depth"], validate)


if __name__ == "__main__":
    main()
