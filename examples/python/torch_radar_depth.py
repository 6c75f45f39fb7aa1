"""Stage 1 (radar → metric depth) from a PyTorch checkpoint, in place of the ONNX
`radar_depth` node: a user with a full-size GRADE model puts it in the graph without
exporting it to ONNX, and runs it on the GPU when there is one. Not run in CI (it needs
PyTorch: `.venv/bin/pip install torch`).

Input `spectrum`: the `fft` node's output, f32 [64, 2, 8, 256, 2]. Output `depth`: metric
depth in metres, f32 [128, 256] (REP 118), the contract of docs/models.md.

`model` is either
- a TorchScript file (`torch.jit.save`, `format = "torchscript"`): any architecture that
  maps a [1, 64, 2, 8, 256, 2] spectrum to [1, 1, 128, 256] metres; or
- a state dict (`torch.save(net.state_dict())`, `format = "state_dict"`) of
  `tools/train/models.py`'s `RadarDepth` with the sizes of one of `tools/train/config.py`'s
  versions (v3, as shipped, or v4: what `tools/train/train_stage1.py` writes).

The spectrum arrives as a read-only numpy view of shared memory; `torch.from_numpy`
wraps it without a copy on the CPU (the one copy on a GPU is the upload), and the depth is
written straight into the loaned output sample.

    [[node]]
    id = "radar_depth"
    exec = "examples/python/torch_radar_depth.py"
    python = ".venv/bin/python"
    params = { model = "ckpt/radar_depth.pt", format = "state_dict", device = "auto" }
    inputs = { spectrum = "fft/spectrum" }
    [node.outputs.depth]
    dtype = "f32"
    shape = [128, 256]
"""

import os
import sys
import warnings

import numpy as np

import gradeflow as gf

SPECTRUM = [64, 2, 8, 256, 2]
DEPTH = [128, 256]

contract = (
    gf.Contract("torch_radar_depth", "Stage 1 radar depth from a PyTorch checkpoint (CPU or CUDA)")
    .param(gf.Param.path("model", required=True, help="the checkpoint (.pt)"))
    .param(gf.Param.string("format", default="torchscript", one_of=["torchscript", "state_dict"],
                           help="a TorchScript module, or a state dict of tools/train's RadarDepth"))
    .param(gf.Param.string("device", default="auto", one_of=["auto", "cpu", "cuda"],
                           help="auto: CUDA when available"))
    .param(gf.Param.int("threads", default=1, min=1, help="CPU threads of torch"))
    .input(gf.Port("spectrum", dtype="f32", shape=SPECTRUM))
    .output(gf.Port("depth", dtype="f32", shape=DEPTH))
)


def load(path, fmt, device, torch):
    """The model on `device`, in eval mode."""
    if fmt == "torchscript":
        net = torch.jit.load(path, map_location=device)
    else:
        train = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools", "train")
        sys.path.insert(0, train)
        import config  # tools/train/config.py: the sizes of each version (v3 shipped, v4)

        state = torch.load(path, map_location="cpu")
        for version in config.VERSIONS:  # the version whose structure the state dict fits
            net = config.build_one("radar_depth", version)
            try:
                net.load_state_dict(state)
                break
            except RuntimeError:
                continue
        else:
            raise gf.ConfigurationError(f"{path} is a state dict of none of tools/train's RadarDepth "
                                        f"versions ({', '.join(config.VERSIONS)})")
        net = net.to(device)
    return net.eval()


def body(node):
    try:
        import torch
    except ImportError as e:
        raise gf.ConfigurationError(f"PyTorch is not installed in {sys.executable}: {e}") from e
    want = node.param("device")
    if want == "cuda" and not torch.cuda.is_available():
        raise gf.ConfigurationError('param "device": "cuda", but torch sees no CUDA device')
    device = torch.device("cuda" if want == "cuda" or (want == "auto" and torch.cuda.is_available()) else "cpu")
    torch.set_num_threads(node.param("threads"))
    try:
        net = load(node.param("model"), node.param("format"), device, torch)
        with torch.inference_mode():
            probe = net(torch.zeros([1] + SPECTRUM, device=device))
    except Exception as e:
        raise gf.ModelError(f'param "model": {node.param("model")} cannot be run: {e}') from e
    if list(probe.shape) != [1, 1] + DEPTH:
        raise gf.ConfigurationError(f'param "model": the model gives {list(probe.shape)}, the node needs {[1, 1] + DEPTH}')
    print(f"torch_radar_depth: {node.param('format')} model on {device}", file=sys.stderr)
    out = node.output("depth")
    # torch warns that the shared-memory view is read-only; the model never writes its input.
    warnings.filterwarnings("ignore", message="The given NumPy array is not writable")
    for s in node.inputs():
        x = torch.from_numpy(s["spectrum"]).to(device, non_blocking=True)
        with torch.inference_mode():
            depth = net(x[None])[0, 0]
        with out.loan(s.meta) as buf:
            np.copyto(buf, depth.float().cpu().numpy())


if __name__ == "__main__":
    gf.run(contract, body)
