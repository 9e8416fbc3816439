"""Export MediaPipe's hand models (palm detector + hand landmark model) to ONNX.

Source: the ``mediapipe==0.10.21`` wheel on PyPI (Apache-2.0), files
``mediapipe/modules/palm_detection/palm_detection_full.tflite`` and
``mediapipe/modules/hand_landmark/hand_landmark_full.tflite``. Both are
converted with ``tf2onnx`` (``python -m tf2onnx.convert --tflite``, opset 17;
``tflite2onnx`` 0.4.1 fails on the palm detector, tf2onnx converts both). The
converted models keep the TFLite NHWC float input layout. After conversion every
per-channel PRelu is rewritten exactly as Relu + two 1x1 depthwise convolutions
(``tools/export/_graph_rewrites.py``), which onnxruntime keeps in its blocked NCHWc
layout: the palm detector runs about 30 % faster on 2 cores, outputs unchanged to ~1e-6.

This runs in a converter environment, never in the runtime one: it needs
``pip``, ``tf2onnx`` and ``tensorflow-cpu`` (for tf2onnx and for checking the
converted model against the TFLite interpreter) in the interpreter that runs it,
e.g. ``python -m venv .venv-export && .venv-export/bin/pip install tensorflow-cpu
tf2onnx==1.17.0 onnxruntime``.

``export(out_dir)`` writes ``palm_detection.onnx`` and ``hand_landmark.onnx`` into
``out_dir`` and returns their manifest entries (dicts with a ``name`` key plus the
fields of the ``[models.NAME]`` table, see the header of models_onnx/manifest.toml).
Run on its own: ``python tools/export/mediapipe_hands.py OUT_DIR`` prints the entries.
"""

from __future__ import annotations

import json
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _graph_rewrites import REWRITE_NAME, canonical_names, rewrite_prelu  # noqa: E402
from _tooling import run_tool, sha256_bytes, sha256_file  # noqa: E402

PACKAGE = "mediapipe"
VERSION = "0.10.21"
LICENSE = "Apache-2.0"
OPSET = 17

MODELS: list[dict[str, Any]] = [
    {
        "name": "palm_detection",
        "member": "mediapipe/modules/palm_detection/palm_detection_full.tflite",
        "head": "mediapipe-palm",
        "inputs": [
            {
                "name": "input_1",
                "shape": [1, 192, 192, 3],
                "dtype": "float32",
                "layout": "NHWC",
                "notes": "RGB in [0, 1], letterboxed (zero border) to 192x192",
            }
        ],
        "outputs": [
            {"name": "Identity", "shape": [1, 2016, 18], "dtype": "float32"},
            {"name": "Identity_1", "shape": [1, 2016, 1], "dtype": "float32"},
        ],
        "notes": "SSD: 2016 anchors (strides 8,16,16,16); Identity = box cx,cy,w,h + 7 keypoints x,y "
        "in 192-pixel units relative to the anchor; Identity_1 = logit score",
    },
    {
        "name": "hand_landmark",
        "member": "mediapipe/modules/hand_landmark/hand_landmark_full.tflite",
        "head": "mediapipe-landmark",
        "inputs": [
            {
                "name": "input_1",
                "shape": [1, 224, 224, 3],
                "dtype": "float32",
                "layout": "NHWC",
                "notes": "RGB in [0, 1], rotated hand crop 224x224",
            }
        ],
        "outputs": [
            {"name": "Identity", "shape": [1, 63], "dtype": "float32"},
            {"name": "Identity_1", "shape": [1, 1], "dtype": "float32"},
            {"name": "Identity_2", "shape": [1, 1], "dtype": "float32"},
            {"name": "Identity_3", "shape": [1, 63], "dtype": "float32"},
        ],
        "notes": "Identity = 21 x (x, y, z) in crop pixels; Identity_1 = presence probability; "
        "Identity_2 = handedness probability of 'Left' (mirrored-image convention); "
        "Identity_3 = 21 world landmarks (metres, crop-aligned axes)",
    },
]








def download_wheel(dest: Path) -> Path:
    """``pip download mediapipe==0.10.21 --no-deps`` into ``dest``; the wheel's path."""
    run_tool(
        [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary", ":all:",
         "-d", str(dest), f"{PACKAGE}=={VERSION}"],
        "pip download",
    )
    wheels = sorted(dest.glob(f"{PACKAGE}-{VERSION}-*.whl"))
    if not wheels:
        raise RuntimeError(f"pip download left no {PACKAGE}-{VERSION} wheel in {dest}")
    return wheels[0]


def _converter_version() -> str:
    import tf2onnx  # noqa: PLC0415 - converter-only dependency

    return str(tf2onnx.__version__)


def check_against_tflite(tflite: Path, onnx_path: Path, seed: int = 0) -> float:
    """Max relative difference of the ONNX outputs vs. the TFLite interpreter on one random input."""
    import numpy as np  # noqa: PLC0415
    import onnxruntime as ort  # noqa: PLC0415

    try:
        from ai_edge_litert.interpreter import Interpreter  # noqa: PLC0415
    except ImportError:
        import tensorflow as tf  # noqa: PLC0415

        Interpreter = tf.lite.Interpreter  # noqa: N806
    interp = Interpreter(model_path=str(tflite))
    interp.allocate_tensors()
    inp = interp.get_input_details()[0]
    x = np.random.default_rng(seed).random(tuple(inp["shape"]), dtype=np.float32)
    interp.set_tensor(inp["index"], x)
    interp.invoke()
    ref = {d["name"]: interp.get_tensor(d["index"]) for d in interp.get_output_details()}
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    outs = sess.run(None, {sess.get_inputs()[0].name: x})
    worst = 0.0
    for meta, value in zip(sess.get_outputs(), outs, strict=True):
        if meta.name not in ref:
            raise RuntimeError(f"{onnx_path}: output {meta.name} has no TFLite counterpart ({list(ref)})")
        r = ref[meta.name]
        worst = max(worst, float(np.abs(r - value).max() / (np.abs(r).max() + 1e-12)))
    return worst


def _normalise(path: Path, doc: str) -> list[str]:
    """Replace the temp-dir path tf2onnx writes into the graph doc string (byte-reproducible
    files) and apply the graph rewrites; returns the names of the rewrites applied."""
    import onnx  # noqa: PLC0415

    model = onnx.load(str(path))
    model.graph.doc_string = doc
    rewrites = [REWRITE_NAME] if rewrite_prelu(model) else []
    graph = model.graph
    canonical_names(graph, keep={t.name for t in graph.input} | {t.name for t in graph.output})
    onnx.save(model, str(path))
    return rewrites


def export(out_dir: str | Path) -> list[dict[str, Any]]:
    """Download, convert and check both models; returns their manifest entries."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    version = _converter_version()
    entries: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="mp-hands-") as tmp_name:
        tmp = Path(tmp_name)
        wheel = download_wheel(tmp)
        with zipfile.ZipFile(wheel) as zf:
            for spec in MODELS:
                data = zf.read(spec["member"])
                tflite = tmp / Path(spec["member"]).name
                tflite.write_bytes(data)
                target = out / f"{spec['name']}.onnx"
                run_tool(
                    [sys.executable, "-m", "tf2onnx.convert", "--tflite", str(tflite),
                     "--output", str(target), "--opset", str(OPSET)],
                    f"tf2onnx on {spec['member']}",
                )
                rewrites = _normalise(target, f"converted with tf2onnx from {PACKAGE}=={VERSION}:{spec['member']}")
                err = check_against_tflite(tflite, target)
                if err > 1e-4:
                    raise RuntimeError(f"{target}: differs from the TFLite interpreter by {err:.2e} (relative)")
                entries.append(
                    {
                        "name": spec["name"],
                        "file": target.name,
                        "sha256": sha256_file(target),
                        "head": spec["head"],
                        "license": LICENSE,
                        "inputs": spec["inputs"],
                        "outputs": spec["outputs"],
                        "notes": spec["notes"],
                        "source": {
                            "registry": "pypi",
                            "package": PACKAGE,
                            "version": VERSION,
                            "file": spec["member"],
                            "sha256": sha256_bytes(data),
                        },
                        "converter": {
                            "name": "tf2onnx",
                            "version": version,
                            "opset": OPSET,
                            "max_rel_error_vs_tflite": float(f"{err:.3g}"),
                            "rewrites": rewrites,
                        },
                    }
                )
    return entries


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print("usage: python tools/export/mediapipe_hands.py OUT_DIR", file=sys.stderr)
        sys.exit(2)
    print(json.dumps(export(sys.argv[1]), indent=2))
