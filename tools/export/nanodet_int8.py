"""Export ``detector_int8``: the shipped NanoDet-g (``detector``, ``nanodet_g.onnx``) with its
convolutions quantised to int8 (onnxruntime static quantisation, QDQ format, per-channel
int8 weights, uint8 activations; only ``Conv`` nodes, everything else stays float).

Calibration: 10 frames of the project's SIL world (``rt.sim.world.SimWorld``, seeds 0-4,
trial = seed, t = 0.3 s and 1.2 s), letterboxed to 256 x 320 like the runtime does: made
by the repository itself, deterministic, no data set needed, and never the COCO images
the agreement is measured on. Min/max calibration (onnxruntime's default). The result
keeps the free ``height`` / ``width`` of the source and runs at any multiple of 32; its
manifest ``input_hw`` is 320 x 416, where it costs what the float model costs at 256 x 320
and agrees with the float model at 320 x 416 far better (docs/models.md).

Needs the project's environment (numba for the SIL renderer, ``onnx`` and
``onnxruntime.quantization``): run ``.venv/bin/python tools/export_models.py --only
nanodet_int8``; from another interpreter without numba it re-runs itself with
``.venv/bin/python`` when that exists. Run after ``nanodet`` (it reads ``nanodet_g.onnx``
from the output folder, else the shipped one, whose sha256 must match the manifest).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _tooling import sha256_file  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
NAME = "detector_int8"
FILE = "nanodet_g_int8.onnx"
SOURCE_NAME = "detector"
SOURCE_FILE = "nanodet_g.onnx"
CALIBRATION_HW = (256, 320)
RUN_HW = (320, 416)  # manifest input_hw: the size it runs at by default (as cheap as the float model at 256 x 320)
CALIBRATION = [(seed, t) for seed in range(5) for t in (0.3, 1.2)]
REQUIRES = ("onnx", "onnxruntime")  # numba too, through the project's venv (see export)


def calibration_frames() -> list[Any]:
    """The SIL renders of CALIBRATION (BGR uint8 640 x 480)."""
    sys.path.insert(0, str(ROOT))
    from rt.sim.world import SimWorld  # noqa: PLC0415

    frames = []
    for seed, t in CALIBRATION:
        world = SimWorld(seed=seed)
        world.new_trial(seed, 0.0)
        bgr, _ = world.render(t, int(t * 30))
        frames.append(bgr.copy())
    return frames


def quantize(source: Path, target: Path) -> None:
    import tempfile  # noqa: PLC0415

    import numpy as np  # noqa: PLC0415
    from onnxruntime.quantization import (  # noqa: PLC0415
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quantize_static,
    )
    from onnxruntime.quantization.shape_inference import quant_pre_process  # noqa: PLC0415

    from rt.perception.letterbox import Letterbox  # noqa: PLC0415

    frames = calibration_frames()
    lb = Letterbox(CALIBRATION_HW, pad_value=0, position="top-left")

    class Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self.i = 0

        def get_next(self) -> dict[str, Any] | None:
            if self.i >= len(frames):
                return None
            x = np.zeros((1, 3, *CALIBRATION_HW), np.float32)
            lb(frames[self.i], x)
            self.i += 1
            return {"images": x}

    with tempfile.TemporaryDirectory(prefix="nanodet-int8-") as tmp:
        pre = Path(tmp) / "pre.onnx"
        quant_pre_process(str(source), str(pre), skip_symbolic_shape=True)
        quantize_static(
            str(pre), str(target), Reader(), quant_format=QuantFormat.QDQ, activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8, per_channel=True, op_types_to_quantize=["Conv"],
        )


def _source(out: Path) -> Path:
    p = out / SOURCE_FILE
    if p.is_file():
        return p
    sys.path.insert(0, str(ROOT))
    from rt.perception.models import model_path  # noqa: PLC0415

    return model_path(SOURCE_NAME)  # hash-checked against the manifest


def export(out_dir: str | Path) -> list[dict[str, Any]]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if importlib.util.find_spec("numba") is None:  # another interpreter (.venv-export): use the project's
        venv = ROOT / ".venv" / "bin" / "python"
        if not venv.exists():
            raise RuntimeError(f"{NAME} needs the project's environment (numba, onnx): run make, then "
                               f"{venv} tools/export_models.py --only nanodet_int8")
        res = subprocess.run([str(venv), __file__, str(out)], capture_output=True, text=True, cwd=ROOT)
        if res.returncode != 0:
            raise RuntimeError(f"{NAME} export failed: {res.stderr.strip()[-2000:]}")
        return json.loads(res.stdout)
    source = _source(out)
    target = out / FILE
    quantize(source, target)
    import onnxruntime as ort  # noqa: PLC0415

    from rt.perception.models import model_entry  # noqa: PLC0415

    base = model_entry(SOURCE_NAME)
    entry: dict[str, Any] = {
        "name": NAME,
        "file": FILE,
        "sha256": sha256_file(target),
        "head": base["head"],
        "license": base["license"],
        "classes": base["classes"],
        "inputs": base["inputs"],
        "input_hw": list(RUN_HW),
        "outputs": base["outputs"],
        "notes": "NanoDet-g as `detector` with its Conv nodes quantised to int8 (QDQ, per-channel weights, uint8 "
        "activations, min/max calibration on 10 SIL renders at 256x320); same inputs, outputs and head",
        "preprocess": dict(base["preprocess"]),
        "head_options": dict(base["head_options"]),
        "source": dict(base["source"], derived_from=SOURCE_NAME, derived_from_sha256=sha256_file(source)),
        "converter": {
            "name": "onnxruntime.quantization.quantize_static",
            "version": ort.__version__,
            "format": "QDQ",
            "op_types": ["Conv"],
            "weights": "int8 per-channel",
            "activations": "uint8",
            "calibration": "SIL renders rt.sim.world.SimWorld seeds 0-4 (trial = seed) at t = 0.3 s and 1.2 s, "
            "letterboxed to 256x320, min/max",
        },
    }
    return [entry]


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print("usage: python tools/export/nanodet_int8.py OUT_DIR", file=sys.stderr)
        sys.exit(2)
    print(json.dumps(export(sys.argv[1])))
