"""Graph passes applied to converted models: an exact PRelu rewrite and canonical names.

PRelu. onnxruntime's NCHWc layout and per-channel PRelu:

onnxruntime's CPU provider runs convolutions in a blocked channel layout (NCHWc). PRelu has
no NCHWc kernel, so every PRelu costs a reorder out of the blocked layout, a broadcast
PRelu and a reorder back in, and the residual Add before it cannot fuse into its
convolution either. MediaPipe's palm detector has 31 of them; on 2 cores they took about a
third of its run time.

Per channel c with slope s_c,

    PRelu(y) = max(y, 0) + s_c * min(y, 0) = s_c * y + (1 - s_c) * Relu(y)

which is exact for any sign of s_c. Both per-channel scalings are 1x1 depthwise
convolutions (``group = C``), so the rewrite is

    r = Relu(y);  u = Conv_1x1,group=C(y; w = s);  z = Conv_1x1,group=C(r; w = 1 - s) + u

and all of it stays in NCHWc: the final Add fuses into the second convolution as its sum
input. The results differ from the original only by float rounding (about 1e-6 relative).

``rewrite_prelu(model)`` edits an ``onnx.ModelProto`` in place and returns how many PRelu
nodes it replaced. Only PRelu on 4-D NCHW tensors with one slope per channel (shape
[C, 1, 1] or [1, C, 1, 1], known as an initializer) is rewritten; any other PRelu is
left as it is. New names are numbered in graph order.

Names. tf2onnx numbers folded constants (``const_fold_opt__N``) in an order that changes
from run to run, so two conversions of the same file differ in bytes though not in content.
``canonical_names(graph, keep)`` puts the nodes in a canonical topological order
(``canonical_order``) and renames every tensor, initializer and node by order of
appearance (names in ``keep``, the graph's inputs and outputs, stay), which makes an
exported file byte-reproducible.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np

REWRITE_NAME = "prelu-as-relu-plus-depthwise-1x1"


def _channel_slopes(arr: np.ndarray) -> np.ndarray | None:
    """The slopes as a [C] vector when ``arr`` holds one slope per channel of an NCHW tensor."""
    shape = tuple(int(d) for d in arr.shape)
    # a 1-D slope would broadcast over the last (width) axis, not the channels
    if (len(shape) == 3 and shape[1:] == (1, 1)) or (len(shape) == 4 and shape[0] == 1 and shape[2:] == (1, 1)):
        flat = np.asarray(arr, dtype=np.float32).reshape(-1)
        return flat if flat.size > 1 else None
    return None


def rewrite_prelu(model: Any) -> int:
    """Replace every per-channel PRelu of ``model`` (an onnx.ModelProto) as described above."""
    from onnx import helper, numpy_helper  # noqa: PLC0415 - export-time dependency

    graph = model.graph
    inits = {i.name: i for i in graph.initializer}
    consumers: dict[str, int] = {}
    for node in graph.node:
        for name in node.input:
            consumers[name] = consumers.get(name, 0) + 1
    new_nodes = []
    new_inits = []
    replaced = 0
    for node in graph.node:
        slope_name = node.input[1] if node.op_type == "PRelu" and len(node.input) == 2 else ""
        slopes = _channel_slopes(numpy_helper.to_array(inits[slope_name])) if slope_name in inits else None
        if slopes is None:
            new_nodes.append(node)
            continue
        replaced += 1
        y, z = node.input[0], node.output[0]
        c = slopes.size
        p = f"prelu_rw{replaced}/"
        new_inits += [
            numpy_helper.from_array(slopes.reshape(c, 1, 1, 1), p + "slope"),
            numpy_helper.from_array((1.0 - slopes).reshape(c, 1, 1, 1), p + "one_minus_slope"),
            numpy_helper.from_array(np.zeros(c, np.float32), p + "zero_bias"),
        ]
        new_nodes += [
            helper.make_node("Relu", [y], [p + "relu"], name=p + "Relu"),
            helper.make_node("Conv", [y, p + "slope", p + "zero_bias"], [p + "scaled"], name=p + "ScaleY",
                             group=c, kernel_shape=[1, 1]),
            helper.make_node("Conv", [p + "relu", p + "one_minus_slope", p + "zero_bias"], [p + "scaled_relu"],
                             name=p + "ScaleRelu", group=c, kernel_shape=[1, 1]),
            helper.make_node("Add", [p + "scaled_relu", p + "scaled"], [z], name=p + "Add"),
        ]
        consumers[slope_name] -= 1
    del graph.node[:]
    graph.node.extend(new_nodes)
    unused = {name for name, n in consumers.items() if n == 0}
    kept = [i for i in graph.initializer if i.name not in unused]
    del graph.initializer[:]
    graph.initializer.extend(kept + new_inits)
    return replaced


def canonical_order(g: Any) -> None:
    """Topological order of the nodes that does not depend on how tf2onnx happened to list
    them: among the ready nodes, pick the smallest (op type, structural ids of the inputs,
    attributes); an initializer's id is the hash of its content, a node output's id is the
    position of its node in the new order and the output index."""
    ids: dict[str, str] = {i.name: f"in:{i.name}" for i in g.input}
    for t in g.initializer:
        ids[t.name] = "init:" + hashlib.sha256(t.SerializeToString(deterministic=True).replace(t.name.encode(), b"")).hexdigest()
    ids[""] = ""
    pending = list(g.node)
    ordered = []
    while pending:
        ready = [n for n in pending if all(x in ids for x in n.input)]
        if not ready:
            raise RuntimeError("graph has a cycle or an undefined input")
        best = min(ready, key=lambda n: (n.op_type, [ids[x] for x in n.input], [a.SerializeToString(deterministic=True) for a in n.attribute]))
        pending.remove(best)
        for k, out in enumerate(best.output):
            ids[out] = f"n{len(ordered)}:{k}"
        ordered.append(best)
    copies = [type(n)() for n in ordered]
    for dst, src in zip(copies, ordered, strict=True):
        dst.CopyFrom(src)
    del g.node[:]
    g.node.extend(copies)


def canonical_names(g: Any, keep: set[str]) -> None:
    """Rename tensors, initializers and nodes by order of appearance: tf2onnx numbers some
    constants in a run-dependent order, and this makes the written file byte-reproducible."""
    canonical_order(g)
    mapping: dict[str, str] = {}

    def canon(name: str) -> str:
        if not name or name in keep:
            return name
        if name not in mapping:
            mapping[name] = f"t{len(mapping)}"
        return mapping[name]

    for i, node in enumerate(g.node):
        node.input[:] = [canon(x) for x in node.input]
        node.output[:] = [canon(x) for x in node.output]
        node.name = f"{node.op_type}_{i}"
    inits = sorted(g.initializer, key=lambda t: int(canon(t.name)[1:]))
    for t in inits:
        t.name = canon(t.name)
    init_copies = [type(t)() for t in inits]
    for dst, src in zip(init_copies, inits, strict=True):
        dst.CopyFrom(src)
    del g.initializer[:]
    g.initializer.extend(init_copies)
    del g.value_info[:]
