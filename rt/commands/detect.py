"""``prosthand detect``: run the object detector on images and print the detections as JSON."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from rt.config import SCHEMA
from rt.errors import InputError
from rt.perception.heads import FORMATS

DEFAULT_MODEL = str(SCHEMA["models"]["detector"].default)

DESCRIPTION = (
    "Run an ONNX object detector on each IMAGE and print one JSON object "
    '{"<image path>": [{"class": name, "score": s, "box": [x1, y1, x2, y2]}, ...], ...}: '
    "boxes in pixels of the original image (x right, y down, x1 < x2, y1 < y2), best score "
    "first, after class-aware NMS. Without --model the runtime's default COCO detector "
    "(models_onnx/manifest.toml entry 'detector_int8', NanoDet-g with int8 convolutions, input "
    "320x416 unless --input-size says otherwise) is used, with its format and classes from the manifest."
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("detect", help="detect objects in images (JSON output)", description=DESCRIPTION)
    p.add_argument("images", nargs="+", metavar="IMAGE", help="image files (anything OpenCV reads)")
    p.add_argument("--model", default=DEFAULT_MODEL,
                   help=f"manifest name or .onnx file (default: {DEFAULT_MODEL}, the runtime's [models] detector default; "
                        "'detector' is the float NanoDet-g)")
    p.add_argument(
        "--format",
        dest="head_format",
        choices=[*FORMATS, "auto"],
        default="auto",
        help="output format of the model; auto = from the manifest (required for other files)",
    )
    p.add_argument("--classes", default=None, help="class-name file, one per line (default: manifest, else COCO-80)")
    p.add_argument("--score-threshold", type=float, default=0.3, help="minimum score (default 0.3)")
    p.add_argument("--iou-threshold", type=float, default=0.45, help="NMS IoU threshold (default 0.45)")
    p.add_argument("--threads", type=int, default=2, help="onnxruntime intra-op threads (default 2)")
    p.add_argument("--input-size", default=None, metavar="HxW",
                   help="model input height x width for a model with a free input size, multiples of 32 "
                        "(default: the manifest's input_hw: 320x416 for detector_int8, 256x320 for detector)")
    p.add_argument("--json", action="store_true", help="print JSON (the only output format; accepted for clarity)")
    p.set_defaults(func=_run)


def read_image(path: str) -> np.ndarray:
    """An image as H x W x 3 uint8 BGR; InputError naming the file when it cannot be read."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"image not found: {p}")
    data = np.fromfile(p, dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if img is None:
        raise InputError(f"cannot read image {p}: not an image format OpenCV decodes")
    return img


def parse_input_size(text: str) -> tuple[int, int]:
    """``"256x320"`` -> (256, 320); InputError naming the option otherwise."""
    parts = text.lower().split("x")
    try:
        h, w = (int(p) for p in parts)
    except ValueError:
        raise InputError(f"--input-size {text!r}: expected HEIGHTxWIDTH, e.g. 256x320") from None
    if h < 32 or w < 32 or h % 32 or w % 32:
        raise InputError(f"--input-size {text!r}: height and width must be multiples of 32")
    return h, w


def _run(args: argparse.Namespace) -> int:
    from rt.perception.detector import Detector

    for name, v in (("--score-threshold", args.score_threshold), ("--iou-threshold", args.iou_threshold)):
        if not 0.0 <= v <= 1.0:
            raise InputError(f"{name} must be in 0..1, got {v}")
    input_hw = parse_input_size(args.input_size) if args.input_size else None
    images = {path: read_image(path) for path in args.images}  # fail before loading the model
    det = Detector(
        model=args.model,
        head_format=args.head_format,
        class_names=args.classes,
        score_threshold=args.score_threshold,
        iou_threshold=args.iou_threshold,
        threads=args.threads,
        input_hw=input_hw,
    )
    out = {path: [d.as_json() for d in det.detect(img)] for path, img in images.items()}
    print(json.dumps(out))
    return 0
