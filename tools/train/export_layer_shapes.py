"""Random-weight stacks of one layer kind at one width and map size, one file per shape
(`<kind>_c<width>_<h>x<w>.onnx`, parity inputs under parity/), so that `time_models` times
tract against onnxruntime layer shape by layer shape in one run (issue 15: which structures
could bring a model within 1.5x of onnxruntime, measured before any retraining).

Each stack is four layers of the kind, each followed by ReLU, on a [1, C, H, W] input:
  c3  3x3 convolution, C -> C (the autoencoder's, U-Net's and refiner's layer)
  c1  1x1 convolution, C -> C (a pure matrix product per pixel)
  dw  depthwise 3x3 then 1x1 convolution (a depthwise-separable block)
  mm  MatMul + bias on [H*W, C] rows (a Linear layer: the transformer's)

    python tools/train/export_layer_shapes.py /tmp/layers
    taskset -c 1 target/release/examples/time_models /tmp/layers 100
"""
import os
import sys

import numpy as np
import torch
from torch import nn

KINDS = ("c3", "c1", "dw", "mm")
WIDTHS = (16, 24, 32, 48, 64, 96, 128)
MAPS = ((16, 32), (32, 64))


class Rows(nn.Module):
    """Linear layers on [rows, C]."""

    def __init__(self, c, n):
        super().__init__()
        self.layers = nn.ModuleList(nn.Linear(c, c) for _ in range(n))

    def forward(self, x):
        for layer in self.layers:
            x = torch.relu(layer(x))
        return x


def stack(kind, c, n=4):
    if kind == "mm":
        return Rows(c, n)
    layer = {
        "c3": lambda: [nn.Conv2d(c, c, 3, 1, 1)],
        "c1": lambda: [nn.Conv2d(c, c, 1)],
        "dw": lambda: [nn.Conv2d(c, c, 3, 1, 1, groups=c), nn.Conv2d(c, c, 1)],
    }[kind]
    return nn.Sequential(*[m for _ in range(n) for m in layer() + [nn.ReLU()]])


def export(out, kind, c, h, w):
    name = f"{kind}_c{c:03d}_{h}x{w}"
    net = stack(kind, c).eval()
    x = torch.randn(h * w, c) if kind == "mm" else torch.randn(1, c, h, w)
    torch.onnx.export(net, (x,), os.path.join(out, f"{name}.onnx"), input_names=["x"],
                      output_names=["y"], opset_version=17, dynamo=False)
    parity = os.path.join(out, "parity", name)
    os.makedirs(parity, exist_ok=True)
    np.save(os.path.join(parity, "in.x.npy"), x.numpy())
    with torch.no_grad():
        np.save(os.path.join(parity, "out.y.npy"), net(x).numpy())


def main(out):
    torch.manual_seed(0)
    os.makedirs(out, exist_ok=True)
    for kind in KINDS:
        for c in WIDTHS:
            for h, w in MAPS:
                export(out, kind, c, h, w)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "/tmp/layers")
