"""Parameter counts and multiply-accumulates (batch 1) of each model: Conv2d / Linear MACs by
forward hooks, plus the attention matmuls of radar_depth analytically. Prints JSON."""
import json
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from config import RADAR, build  # noqa: E402
from export import io_spec  # noqa: E402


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


def main():
    res = {}
    for name, net in build().items():
        ins, _ = io_spec(name, net)
        args = [torch.rand(s) for _, s in ins]
        m = macs(net, args)
        if name == "radar_depth":
            ntok = (64 // RADAR["pd"]) * (256 // RADAR["pr"])
            m += RADAR["layers"] * 2 * ntok * ntok * RADAR["d"]
        res[name] = {"params": sum(p.numel() for p in net.parameters()), "MMACs": round(m / 1e6, 1)}
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
