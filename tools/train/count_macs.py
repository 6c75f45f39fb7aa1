"""Parameter counts and multiply-accumulates (batch 1) of each model: Conv2d / Linear MACs by
forward hooks, plus radar_depth's attention matmuls and angle projection analytically, and the
diffusion stack (encoder once, 8 U-Net steps, decoder) against the refiner control, which must
be within 15 % of 8 U-Net steps + decoder (issue 16). Prints JSON.

    python tools/train/count_macs.py [--version v4]
"""
import argparse
import json
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from config import VERSIONS, build  # noqa: E402
from export import io_spec  # noqa: E402

DDIM_STEPS = 8


def macs(net, args):
    tot = [0]

    def hook(m, i, o):
        if isinstance(m, torch.nn.Conv2d):
            tot[0] += o.numel() * (m.in_channels // m.groups) * m.kernel_size[0] * m.kernel_size[1]
        elif isinstance(m, torch.nn.Linear):
            tot[0] += o.numel() * m.in_features

    hs = [m.register_forward_hook(hook) for m in net.modules() if isinstance(m, (torch.nn.Conv2d, torch.nn.Linear))]
    with torch.no_grad():
        net.eval()(*args)
    for h in hs:
        h.remove()
    return tot[0]


def count(version):
    res = {}
    for name, net in build(version).items():
        ins, _ = io_spec(name, net)
        m = macs(net, [torch.rand(s) for _, s in ins])
        if name == "radar_depth":
            r = VERSIONS[version][name]
            ntok = (64 // r["pd"]) * (256 // r["pr"])
            m += r["layers"] * 2 * ntok * ntok * r["d"]
            m += 64 * 2 * 8 * 256 * 2 * r.get("angle", 0)  # the angle projection's MatMul
        res[name] = {"params": sum(p.numel() for p in net.parameters()), "MMACs": round(m / 1e6, 1)}
    stack = DDIM_STEPS * res["unet"]["MMACs"] + res["vae_decoder"]["MMACs"]
    res["diffusion_stack"] = {"MMACs_8_unet_plus_decoder": round(stack, 1),
                              "MMACs_with_encoder": round(stack + res["vae_encoder"]["MMACs"], 1)}
    if "refiner" in res:
        res["diffusion_stack"]["refiner_ratio"] = round(res["refiner"]["MMACs"] / stack, 3)
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--version", default="v4", choices=sorted(VERSIONS))
    print(json.dumps(count(ap.parse_args().version), indent=1))


if __name__ == "__main__":
    main()
