"""Random-weight exports of the v3 structure and the v4 candidates into one directory, one file
per variant (`<model>.<variant>.onnx`, parity inputs under parity/), so that
`time_models` times them all in one run, interleaved (issue 15: measured, not guessed).

    python tools/train/export_candidates.py /tmp/v4cand [model ...]
    taskset -c 1 target/release/examples/time_models /tmp/v4cand 100
"""
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from config import build_one  # noqa: E402
from export import export_one  # noqa: E402

# (model, variant, version, overrides of that version's widths)
CANDIDATES = [
    ("radar_depth", "v3", "v3", {}),
    ("radar_depth", "matmul", "v3", dict(embed="matmul")),
    ("radar_depth", "matmul_angle4", "v3", dict(embed="matmul", angle=4)),
    ("radar_depth", "conv_angle4_shuffle", "v4", dict(embed="conv")),
    ("radar_depth", "v4", "v4", {}),
    ("vae_encoder", "v3", "v3", {}),
    ("vae_encoder", "v4", "v4", {}),
    # The distilled autoencoder's structure (config.FAST_AUTOENCODER), and it narrowed at 32x64.
    ("vae_encoder", "fast", "v4", dict(blocks=(0, 0, 0, 1))),
    ("vae_encoder", "fast_w16", "v4", dict(blocks=(0, 0, 0, 1), ch=(8, 16, 16, 32))),
    ("vae_decoder", "v3", "v3", {}),
    ("vae_decoder", "v4", "v4", {}),
    ("vae_decoder", "fast", "v4", dict(blocks=(0, 0, 0, 1))),
    ("vae_decoder", "fast_w16", "v4", dict(blocks=(0, 0, 0, 1), ch=(4, 8, 16, 32))),
    ("unet", "v3", "v3", {}),
    ("unet", "v3_layernorm", "v3", dict(norm="layernorm")),
    ("unet", "v3_matmulnorm", "v3", dict(norm="matmul")),
    ("unet", "v3_nonorm", "v3", dict(norm="none")),
    ("unet", "v4", "v4", {}),
    ("unet", "v4_manualnorm", "v4", dict(norm="manual")),
    ("unet", "v4_nonorm", "v4", dict(norm="none")),
    ("rgb_guidance", "v3", "v3", {}),
    ("rgb_guidance", "v3_unshuffle", "v3", dict(unshuffle=4)),
    ("rgb_guidance", "v4", "v4", {}),
    ("refiner", "v4", "v4", {}),
]


def main(out, only=None):
    torch.manual_seed(0)
    torch.set_num_threads(2)
    os.makedirs(out, exist_ok=True)
    for name, variant, version, kw in CANDIDATES:
        if only and name not in only:
            continue
        net = build_one(name, version, **kw)
        if name == "rgb_guidance":  # zero-initialised outputs would make parity vacuous
            for z in (net.z_mid, net.z_up2, net.z_up1):
                torch.nn.init.normal_(z.weight, std=0.05)
        if name == "refiner":
            torch.nn.init.normal_(net.out[1].weight, std=0.05)
        export_one(name, net, out, os.path.join(out, "parity"), file=f"{name}.{variant}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "/tmp/v4cand", sys.argv[2:])
