"""Rebuild PyTorch checkpoints of shipped models from their ONNX files, checked against the
parity tensors: for continuing from a model whose training checkpoint is gone (v4's Stage-2
chain, MODEL_CARD.md), e.g. to distil the U-Net or to cache conditions in torch.

An export renames or reshapes some weights (constant folding turns a Linear's weight into its
transpose, a norm's affine into [C, 1, 1]). So each model is first exported here with random
weights, by export.py's own settings: its initializers are then matched to the parameters
they came from by value (random values match one parameter only), which gives, per
initializer name, the parameter and the reshape or transpose between them. The shipped file,
traced from the same code, has the same names; its values are mapped back through them. A
model loads only if every parameter and buffer is recovered and PyTorch on the parity inputs
reproduces the parity outputs (≤ 1e-5 relative). A BatchNorm folded into its convolution at
export (radar_depth's decoder, rgb_depth) has no initializer of its own, so those models are
refused, naming the parameters that were not found.

    python tools/train/from_onnx.py --models models/grade-sim --out CKPT [--only unet rgb_guidance]

Writes <out>/<name>.pt (a state dict, as the training stages do) and prints each one's
weights_sha256.
"""
import argparse
import glob
import os
import sys
import tempfile

import numpy as np
import onnx
import torch
from onnx import numpy_helper

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402
import export as E  # noqa: E402
import tract_ops  # noqa: E402
from config import build_one  # noqa: E402

MODELS = ["radar_depth", "vae_encoder", "vae_decoder", "unet", "rgb_guidance", "rgb_depth", "refiner"]


def export_random(name, net, path):
    """`net` exported as export.py exports `name` (same inputs, axes, folding, rewrites)."""
    ins, outs = E.io_spec(name, net)
    feeds = E.parity_inputs(name, ins)
    dynamic = {t: {axis: "N"} for t, axis in E.BATCHED.get(name, {}).items()}
    with torch.no_grad():
        torch.onnx.export(net.eval(), tuple(torch.from_numpy(feeds[n]) for n, _ in ins), path,
                          input_names=[n for n, _ in ins], output_names=outs, opset_version=E.OPSET,
                          dynamo=False, do_constant_folding=True, dynamic_axes=dynamic or None)
    m, _ = tract_ops.rewrite(onnx.load(path))
    return {i.name: numpy_helper.to_array(i) for i in m.graph.initializer}


def mapping(net, inits):
    """{parameter or buffer name: (initializer name, 'reshape' | 'transpose')} by value."""
    found = {}
    for k, t in net.state_dict().items():
        v = t.detach().numpy()
        if v.size < 2:  # a scalar matches by accident; the parity check covers it
            continue
        for n, a in inits.items():
            if a.size != v.size or a.dtype != v.dtype:
                continue
            if np.array_equal(a.reshape(v.shape), v):
                found[k] = (n, "reshape")
                break
            if v.ndim == 2 and a.shape == v.T.shape and np.array_equal(a, v.T):
                found[k] = (n, "transpose")
                break
    return found


def recover(name, model_dir, tmp):
    torch.manual_seed(12345)
    net = build_one(name)
    with torch.no_grad():  # distinct values everywhere: an initialisation's ones and zeros repeat
        for p in net.parameters():
            p.normal_()
    random_sd = {k: v.clone() for k, v in net.state_dict().items()}
    where = mapping(net, export_random(name, net, os.path.join(tmp, f"{name}.onnx")))
    shipped = {i.name: numpy_helper.to_array(i)
               for i in onnx.load(os.path.join(model_dir, f"{name}.onnx")).graph.initializer}
    sd, kept = {}, []
    for k, v in random_sd.items():
        if k not in where:
            # Not an initializer of its own (a buffer computed from the config, or folded
            # into another constant): the rebuilt net's value, which parity then checks.
            kept.append(k)
            sd[k] = v
            continue
        n, how = where[k]
        if n not in shipped:
            raise SystemExit(f"{name}: initializer {n} (of {k}) is not in the shipped file: other code exported it")
        a = shipped[n]
        sd[k] = torch.from_numpy(np.array(a.T if how == "transpose" else a.reshape(v.shape)))
    net.load_state_dict(sd, strict=True)
    worst = parity(name, net, os.path.join(model_dir, "parity", name))
    return net, kept, worst


def parity(name, net, parity_dir):
    """Worst relative error of `net` against the parity outputs on the parity inputs."""
    ins, outs = E.io_spec(name, net)
    feeds = {n: np.load(os.path.join(parity_dir, f"in.{n}.npy")) for n, _ in ins}
    with torch.no_grad():
        got = net.eval()(*(torch.from_numpy(feeds[n]) for n, _ in ins))
    got = got if isinstance(got, tuple) else (got,)
    worst = 0.0
    for o, g in zip(outs, got):
        want = np.load(os.path.join(parity_dir, f"out.{o}.npy"))
        worst = max(worst, float(np.abs(g.numpy() - want).max()) / max(float(np.abs(want).max()), 1e-6))
    return worst


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", default="models/grade-sim")
    ap.add_argument("--out", required=True)
    ap.add_argument("--only", nargs="*")
    a = ap.parse_args()
    torch.set_num_threads(1)
    os.makedirs(a.out, exist_ok=True)
    names = [n for n in MODELS if (not a.only or n in a.only)
             and os.path.exists(os.path.join(a.models, f"{n}.onnx"))]
    failed = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            net, kept, worst = recover(name, a.models, tmp)
            ok = worst <= 1e-5
            print(f"{name}: parity {worst:.2e} {'OK' if ok else 'FAIL'}; not in the file, so taken from the "
                  f"config: {kept or 'nothing'}", flush=True)
            if not ok:
                failed.append(name)
                continue
            sd = net.state_dict()
            torch.save(sd, os.path.join(a.out, f"{name}.pt"))
            print(f"  {name}.pt weights_sha256 {C.weights_sha256(sd)}", flush=True)
    if failed:
        raise SystemExit(f"not recovered: {', '.join(failed)}")


if __name__ == "__main__":
    main()
