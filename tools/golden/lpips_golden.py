"""Golden vectors for the metrics node's LPIPS plumbing, from the `lpips` package.

The ImageNet AlexNet weights are not reachable here, so the package's `LPIPS` model runs
with a small fixed backbone (two seeded conv stages) and seeded linear heads in place of
AlexNet's; everything else — the scaling layer, channel normalisation, squared differences,
1×1 heads, spatial averaging, the sum over layers — is the package's own `forward`. The
model is exported to ONNX with the contract the metrics node takes (`in0`, `in1`
[1, 3, H, W] in [-1, 1]), and the package's distances for a few depth-map pairs are stored.

    python3 -m venv /tmp/lp && /tmp/lp/bin/pip install torch onnx lpips==0.1.4
    /tmp/lp/bin/python tools/golden/lpips_golden.py nodes/metrics/tests/golden
"""

import json
import os
import sys

import lpips
import numpy as np
import torch
from torch import nn


class TinyBackbone(nn.Module):
    def __init__(self):
        super().__init__()
        self.s1 = nn.Sequential(nn.Conv2d(3, 8, 3, stride=2, padding=1), nn.ReLU())
        self.s2 = nn.Sequential(nn.Conv2d(8, 16, 3, stride=2, padding=1), nn.ReLU())

    def forward(self, x):
        h1 = self.s1(x)
        return [h1, self.s2(h1)]


class Exported(nn.Module):
    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, in0, in1):
        return self.model(in0, in1, normalize=False)


def main(out_dir):
    torch.manual_seed(0)
    model = lpips.LPIPS(net="alex", pretrained=True, pnet_rand=True, verbose=False)
    model.net = TinyBackbone()
    model.chns = [8, 16]
    model.L = 2
    model.lins = nn.ModuleList([lpips.NetLinLayer(8), lpips.NetLinLayer(16)])
    for lin in model.lins:
        for p in lin.parameters():
            p.data = p.data.abs()
    model.eval()
    h, w = 32, 64
    rng = np.random.default_rng(11)
    y, x = np.mgrid[0:h, 0:w] / w
    cases = []
    for k in range(3):
        a = np.clip(0.3 + 0.4 * x + 0.05 * rng.standard_normal((h, w)), 0, 1)
        b = np.clip(a + (0.1 * k) * np.sin(8 * y + 3 * x) + 0.03 * rng.standard_normal((h, w)), 0, 1)
        t = lambda v: torch.tensor(np.repeat((2 * v - 1)[None, None], 3, axis=1), dtype=torch.float32)
        with torch.no_grad():
            d = float(model(t(a), t(b), normalize=False).reshape(()))
        cases.append(dict(h=h, w=w, a=a.ravel().tolist(), b=b.ravel().tolist(), lpips=d))
    dummy = torch.zeros(1, 3, h, w)
    torch.onnx.export(Exported(model), (dummy, dummy), os.path.join(out_dir, "lpips_tiny.onnx"),
                      input_names=["in0", "in1"], output_names=["distance"], opset_version=17,
                      dynamo=False)
    with open(os.path.join(out_dir, "lpips.json"), "w") as f:
        json.dump(dict(lpips=lpips.__version__ if hasattr(lpips, "__version__") else "0.1.4",
                       cases=cases), f)


if __name__ == "__main__":
    main(sys.argv[1])
