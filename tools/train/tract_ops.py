"""Rewrite ONNX ops that tract runs slowly into exact equivalents it runs fast.

tract's linear Resize resamples one axis at a time through a generic gather-and-weigh loop
(`resample_axis`, 14 % of the shipped models' time under `perf`). Every linear Resize we
export is a ×2 upsampling of H and W (half_pixel), which has an exact form in ops tract
lowers to slices, copies and element-wise arithmetic: per axis,
out[2i] = ¾·x[i] + ¼·x[i−1] and out[2i+1] = ¾·x[i] + ¼·x[i+1], indices clamped at the
borders (what half_pixel does there), interleaved by Concat and Reshape. The weights are
Resize's own, so results agree to float rounding (≤ 1.5e-6 on the shipped models).

Nearest ×2 Resizes are left alone: as Unsqueeze → Expand → Reshape, tract ran the U-Net and
the decoder slower (1.63 → 1.78 ms and 6.8 → 9.5 ms, measured side by side).

    python tools/train/tract_ops.py models/grade-sim/*.onnx     # rewrites the files in place

export.py applies `rewrite` to every model it exports.
"""
import sys

import numpy as np
import onnx
from onnx import helper, numpy_helper, shape_inference


def _constant(graph, name, value):
    """The name of an initializer holding `value` (int64 or float32)."""
    graph.initializer.append(numpy_helper.from_array(np.asarray(value), name))
    return name


def _values(graph):
    """Constant tensors by name: initializers and Constant node outputs."""
    out = {i.name: numpy_helper.to_array(i) for i in graph.initializer}
    for n in graph.node:
        if n.op_type == "Constant" and n.attribute and n.attribute[0].name == "value":
            out[n.output[0]] = numpy_helper.to_array(n.attribute[0].t)
    return out


def _shapes(model):
    inferred = shape_inference.infer_shapes(model)
    shapes = {}
    for v in list(inferred.graph.value_info) + list(inferred.graph.input) + list(inferred.graph.output):
        dims = [d.dim_value if d.HasField("dim_value") else None for d in v.type.tensor_type.shape.dim]
        shapes[v.name] = dims
    return shapes


def _linear_axis(graph, x, shape, axis, out, tag):
    """Nodes upsampling `x` ×2 along `axis` (half_pixel linear) into `out`; the new shape."""
    size = shape[axis]
    quarter = _constant(graph, f"{tag}/quarter", np.float32(0.25))
    three_quarters = _constant(graph, f"{tag}/three_quarters", np.float32(0.75))
    ax = _constant(graph, f"{tag}/axis", np.array([axis], np.int64))

    def sl(start, end, name):
        return helper.make_node("Slice", [x, _constant(graph, f"{tag}/{name}_s", np.array([start], np.int64)),
                                          _constant(graph, f"{tag}/{name}_e", np.array([end], np.int64)), ax],
                                [f"{tag}/{name}"])

    nodes = [sl(0, 1, "first"), sl(0, size - 1, "head"), sl(1, size, "tail"), sl(size - 1, size, "last"),
             helper.make_node("Concat", [f"{tag}/first", f"{tag}/head"], [f"{tag}/prev"], axis=axis),
             helper.make_node("Concat", [f"{tag}/tail", f"{tag}/last"], [f"{tag}/next"], axis=axis),
             helper.make_node("Mul", [x, three_quarters], [f"{tag}/centre"]),
             helper.make_node("Mul", [f"{tag}/prev", quarter], [f"{tag}/prev_q"]),
             helper.make_node("Mul", [f"{tag}/next", quarter], [f"{tag}/next_q"]),
             helper.make_node("Add", [f"{tag}/centre", f"{tag}/prev_q"], [f"{tag}/even"]),
             helper.make_node("Add", [f"{tag}/centre", f"{tag}/next_q"], [f"{tag}/odd"])]
    inner = _constant(graph, f"{tag}/inner", np.array([axis + 1], np.int64))
    nodes += [helper.make_node("Unsqueeze", [f"{tag}/even", inner], [f"{tag}/even1"]),
              helper.make_node("Unsqueeze", [f"{tag}/odd", inner], [f"{tag}/odd1"]),
              helper.make_node("Concat", [f"{tag}/even1", f"{tag}/odd1"], [f"{tag}/pairs"], axis=axis + 1)]
    doubled = list(shape)
    doubled[axis] *= 2
    nodes.append(helper.make_node("Reshape", [f"{tag}/pairs", _constant(graph, f"{tag}/shape", np.array(doubled, np.int64))], [out]))
    return nodes, doubled


def rewrite(model):
    """The model with every linear ×2 (H, W) Resize replaced, and how many there were."""
    graph = model.graph
    values = _values(graph)
    shapes = _shapes(model)
    nodes, replaced = [], 0
    for i, node in enumerate(graph.node):
        attrs = {a.name: helper.get_attribute_value(a) for a in node.attribute}
        attrs = {k: v.decode() if isinstance(v, bytes) else v for k, v in attrs.items()}
        scales = values.get(node.input[2]) if node.op_type == "Resize" and len(node.input) > 2 else None
        shape = shapes.get(node.input[0]) if node.op_type == "Resize" else None
        if (scales is None or scales.tolist() != [1.0, 1.0, 2.0, 2.0] or not shape or None in shape
                or len(shape) != 4):
            nodes.append(node)
            continue
        mode = attrs.get("mode", "nearest")
        transform = attrs.get("coordinate_transformation_mode", "half_pixel")
        tag = f"tract_ops/{i}"
        if mode == "linear" and transform == "half_pixel":
            rows, tall = _linear_axis(graph, node.input[0], shape, 2, f"{tag}/rows", f"{tag}/h")
            cols, _ = _linear_axis(graph, f"{tag}/rows", tall, 3, node.output[0], f"{tag}/w")
            nodes += rows + cols
        else:
            nodes.append(node)
            continue
        replaced += 1
    # The scales of the replaced Resizes are no longer read.
    used = {name for n in nodes for name in n.input} | {o.name for o in graph.output}
    nodes = [n for n in nodes if n.op_type != "Constant" or any(o in used for o in n.output)]
    del graph.node[:]
    graph.node.extend(nodes)
    onnx.checker.check_model(model, full_check=True)
    return model, replaced


def main(paths):
    for path in paths:
        model, replaced = rewrite(onnx.load(path))
        onnx.save(model, path)
        print(f"{path}: {replaced} Resize rewritten")


if __name__ == "__main__":
    main(sys.argv[1:])
