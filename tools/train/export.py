"""Export GRADE-sim models to ONNX (opset 17, the batch-1 shapes of docs/models.md), check them
with onnx.checker and onnxruntime against PyTorch, and write parity tensors. The U-Net alone has
a symbolic batch `N` on `sample`, `timestep` and `model_output` (guidance stays batch 1 and
broadcasts), so the diffusion node can draw K samples in one call per step; its parity is also
checked at batch BATCH_CHECK.

    python tools/train/export.py --ckpt /work/ckpt4 --out /work/stage-models4     # trained (v4)
    python tools/train/export.py --random --out /tmp/random-v4                     # untrained
    python tools/train/export.py --ckpt CK --only unet_2step unet_1step           # students

A distilled student `unet_<N>step` (train_distill.py) is exported under the U-Net's contract to
<out>/unet_<N>step.onnx, the file the diffusion node serves for steps = N.

A trained export also writes <out>/training_manifest.json: every stage's manifest of
<ckpt>/stages/ (args, seeds, steps, wall time, validation figures, weight hashes) and the
SHA-256 of every file of <out>, for the model card to quote (with `--only`, added to the
stages the manifest already records).
"""
import argparse
import json
import os
import glob
import re
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import models as M  # noqa: E402
import tract_ops  # noqa: E402
import common as C  # noqa: E402
from config import SCHEDULER_CONFIG, DEPTH_NORMALIZATION, FAST_AUTOENCODER, VERSIONS, build, build_one  # noqa: E402

OPSET = 17
# Models exported with a symbolic batch axis: {name: {tensor: axis}}.
BATCHED = {"unet": {"sample": 0, "timestep": 0, "model_output": 0}}
BATCH_CHECK = 4
STUDENT = re.compile(r"unet_\d+step")


def contract_of(name):
    """The shipped model whose contract the file `name` honours (a student's is the U-Net's, the
    distilled autoencoder's the autoencoder's)."""
    if STUDENT.fullmatch(name):
        return "unet"
    return FAST_AUTOENCODER.get(name, (name,))[0]


def io_spec(name, net):
    """(inputs: [(name, shape)], outputs: [name]) of each shipped model."""
    if name == "radar_depth":
        return [("spectrum", (1, 64, 2, 8, 256, 2))], ["depth"]
    if name == "vae_encoder":
        return [("depth", (1, 1, 128, 256))], ["latent"]
    if name == "vae_decoder":
        return [("latent", (1, M.LATENT_CH, 16, 32))], ["depth"]
    if name == "unet":
        return ([("sample", (1, 2 * M.LATENT_CH, 16, 32)), ("timestep", (1,))]
                + list(net.guidance_shapes())), ["model_output"]
    if name == "rgb_guidance":
        return [("rgb", (1, 3, 128, 256))], [n for n, _ in net.guidance_shapes()]
    if name == "rgb_depth":
        return [("rgb", (1, 3, 128, 256))], ["depth"]
    if name == "refiner":
        return [("radar_depth", (1, 1, 128, 256))], ["depth"]
    raise KeyError(name)


def parity_inputs(name, shapes, seed=1234):
    """Fixed, plausible parity inputs (seeded)."""
    rng = np.random.default_rng(seed)
    out = {}
    for n, s in shapes:
        if n == "spectrum":
            x = np.empty(s, np.float32)
            x[..., 0] = rng.gamma(0.5, 20.0, size=s[:-1]).astype(np.float32)
            x[..., 1] = rng.random(size=s[:-1], dtype=np.float32)
        elif n == "timestep":
            x = np.array([499.0], np.float32)
        elif n == "rgb":
            x = rng.random(size=s, dtype=np.float32)
        elif n == "depth":
            x = rng.uniform(-1, 1, size=s).astype(np.float32)
        elif n == "radar_depth":
            x = rng.uniform(0, M.MAX_DEPTH_M, size=s).astype(np.float32)
        else:
            x = rng.standard_normal(size=s).astype(np.float32)
            if n.startswith("guidance_"):
                x *= 0.1
        out[n] = x
    return out


def export_one(name, net, out_dir, parity_dir, sample=None, file=None):
    """Export `net` as the model `name` of the contract, to <out_dir>/<file or name>.onnx."""
    net = net.eval()
    ins, outs = io_spec(name, net)
    feeds = sample if sample is not None else parity_inputs(name, ins)
    args = tuple(torch.from_numpy(feeds[n]) for n, _ in ins)
    batched = BATCHED.get(name, {})
    name = file or name
    path = os.path.join(out_dir, f"{name}.onnx")
    with torch.no_grad():
        ref = net(*args)
        ref = ref if isinstance(ref, tuple) else (ref,)
        dynamic = {t: {axis: "N"} for t, axis in batched.items()}
        torch.onnx.export(net, args, path, input_names=[n for n, _ in ins], output_names=outs,
                          opset_version=OPSET, dynamo=False, do_constant_folding=True,
                          dynamic_axes=dynamic or None)
    import onnx
    import onnxruntime as ort
    # Ops tract runs slowly, rewritten exactly; the parity check below runs on the result.
    m, _ = tract_ops.rewrite(onnx.load(path))
    onnx.save(m, path)
    onnx.checker.check_model(m, full_check=True)
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
    assert [i.name for i in sess.get_inputs()] == [n for n, _ in ins], name
    assert [o.name for o in sess.get_outputs()] == outs, name
    got = sess.run(outs, feeds)
    worst = 0.0
    os.makedirs(os.path.join(parity_dir, name), exist_ok=True)
    for n, _ in ins:
        np.save(os.path.join(parity_dir, name, f"in.{n}.npy"), feeds[n])
    for n, r, g in zip(outs, ref, got):
        r = r.numpy()
        assert r.shape == g.shape, (name, n, r.shape, g.shape)
        scale = max(float(np.abs(r).max()), 1e-6)
        err = float(np.abs(r - g).max()) / scale
        worst = max(worst, err)
        np.save(os.path.join(parity_dir, name, f"out.{n}.npy"), r.astype(np.float32))
    if batched:
        worst = max(worst, batch_parity(net, sess, ins, outs, feeds, batched))
    status = "OK" if worst <= 1e-4 else "FAIL"
    print(f"{name}: {os.path.getsize(path) / 1e6:.2f} MB, params {sum(p.numel() for p in net.parameters())}, "
          f"ORT vs torch max rel err {worst:.2e} {status}", flush=True)
    if worst > 1e-4:
        raise SystemExit(f"parity failure in {name}")
    return worst


def batch_parity(net, sess, ins, outs, feeds, axes, batch=BATCH_CHECK):
    """onnxruntime against PyTorch at `batch` on the batched tensors (each row its own draw),
    the others as given; the worst relative error."""
    rng = np.random.default_rng(99)
    batched = dict(feeds)
    for n, axis in axes.items():
        if n in feeds:
            reps = [1] * feeds[n].ndim
            reps[axis] = batch
            x = np.tile(feeds[n], reps)
            if n != "timestep":  # one timestep for the whole batch, as the sampler runs it
                x = x + 0.1 * rng.standard_normal(x.shape).astype(np.float32)
            batched[n] = x.astype(np.float32)
    with torch.no_grad():
        ref = net(*(torch.from_numpy(batched[n]) for n, _ in ins))
    ref = ref if isinstance(ref, tuple) else (ref,)
    got = sess.run(outs, batched)
    worst = 0.0
    for r, g in zip(ref, got):
        r = r.numpy()
        assert r.shape == g.shape and r.shape[0] == batch, (r.shape, g.shape)
        worst = max(worst, float(np.abs(r - g).max()) / max(float(np.abs(r).max()), 1e-6))
    return worst


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", default="/work/ckpt")
    ap.add_argument("--out", default="models/grade-sim")
    ap.add_argument("--random", action="store_true", help="export untrained (random-init) weights")
    ap.add_argument("--only", nargs="*", help="these models (or students unet_<N>step, the distilled "
                    "autoencoder vae_encoder_fast vae_decoder_fast) only")
    ap.add_argument("--version", default="v4", choices=sorted(VERSIONS), help="the structure of config.py")
    a = ap.parse_args()
    torch.manual_seed(0)
    torch.set_num_threads(2)
    os.makedirs(a.out, exist_ok=True)
    parity_dir = os.path.join(a.out, "parity")
    nets = build(a.version)
    for name in a.only or []:
        if contract_of(name) not in nets:
            raise SystemExit(f"--only {name}: not a model of {a.version}, a student unet_<N>step nor the "
                             "distilled autoencoder")
        if name not in nets:
            nets[name] = build_one(name if name in FAST_AUTOENCODER else contract_of(name), a.version)
    selected = {n: net for n, net in nets.items() if not a.only or n in a.only}
    if a.random:
        # Untrained export: zero-initialised guidance convs would make the parity outputs all
        # zeros, so give them small random weights here (trained export: the trained weights).
        g = nets["rgb_guidance"]
        for z in (g.z_mid, g.z_up2, g.z_up1):
            torch.nn.init.normal_(z.weight, std=0.05)
            torch.nn.init.normal_(z.bias, std=0.05)
        if "refiner" in nets:  # likewise its zero-initialised output conv
            torch.nn.init.normal_(nets["refiner"].out[1].weight, std=0.05)
    else:
        for name, net in selected.items():
            p = os.path.join(a.ckpt, f"{name}.pt")
            if not os.path.exists(p):
                raise SystemExit(f"missing checkpoint {p}")
            net.load_state_dict(torch.load(p, map_location="cpu"))
    for name, net in selected.items():
        contract = contract_of(name)
        export_one(contract, net, a.out, parity_dir, file=None if contract == name else name)
    with open(os.path.join(a.out, "scheduler_config.json"), "w") as f:
        json.dump(SCHEDULER_CONFIG, f, indent=2)
        f.write("\n")
    with open(os.path.join(a.out, "depth_normalization.json"), "w") as f:
        json.dump(DEPTH_NORMALIZATION, f, indent=2)
        f.write("\n")
    if not a.random:
        write_manifest(a.ckpt, a.out, keep=bool(a.only))


def write_manifest(ckpt, out, keep=False):
    """<out>/training_manifest.json from <ckpt>/stages/; `keep`: over the stages an existing
    manifest records (an `--only` export adds its stages to those of the models it keeps)."""
    path = os.path.join(out, "training_manifest.json")
    stages = {}
    if keep and os.path.exists(path):
        with open(path) as f:
            stages = json.load(f)["stages"]
    for p in sorted(glob.glob(os.path.join(ckpt, "stages", "*.json"))):
        with open(p) as f:
            stages[os.path.basename(p)[:-5]] = json.load(f)
    files = sorted(glob.glob(os.path.join(out, "*.onnx")) + glob.glob(os.path.join(out, "*.json")))
    C.write_json_atomic({"stages": stages,
                         "files_sha256": {os.path.basename(p): C.file_sha256(p) for p in files
                                          if not p.endswith("training_manifest.json")}},
                        path)


if __name__ == "__main__":
    main()
