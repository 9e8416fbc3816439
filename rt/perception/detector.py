"""Object detector: letterbox -> ONNX (IO-bound session) -> head adapter -> class-aware NMS.

``Detector(model, head_format, class_names).detect(bgr)`` returns
``Detection(class_id, class_name, score, box=(x1, y1, x2, y2))`` in pixels of the
original image, best score first. ``model`` is a manifest name (hash-checked; its
head format, class file, preprocessing and head options come from the manifest
entry) or an ``.onnx`` path. Preprocessing defaults per head format are in
``PREPROCESS``; a manifest entry may override them with a ``preprocess`` table
(keys ``rgb``, ``scale``, ``pad``, ``position``) and pass adapter options with a
``head_options`` table.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rt.errors import ModelError
from rt.perception.heads import FORMATS, make_head
from rt.perception.letterbox import Letterbox, unletterbox_boxes
from rt.perception.models import (
    MODELS_DIR,
    classes_file,
    is_plain_path,
    load_class_names,
    load_manifest,
    model_entry,
    model_path,
)
from rt.perception.nms import nms_class_aware
from rt.perception.onnx_session import OnnxSession
from rt.perception.ort_graph_cache import resolve_dir

# rgb: feed RGB instead of BGR; scale: multiply 0..255 pixel values; pad: letterbox fill;
# position: where the resized image sits on the canvas.
PREPROCESS: dict[str, dict[str, Any]] = {
    "yolox": {"rgb": False, "scale": 1.0, "pad": 114, "position": "top-left"},
    "yolov5": {"rgb": True, "scale": 1.0 / 255.0, "pad": 114, "position": "center"},
    "yolov8": {"rgb": True, "scale": 1.0 / 255.0, "pad": 114, "position": "center"},
    "nanodet": {"rgb": False, "scale": 1.0, "pad": 0, "position": "top-left"},
}

COCO80_FILE = MODELS_DIR / "coco80.txt"


def _manifest_name_of(path: Path) -> str | None:
    """The manifest entry whose file is ``path`` (same resolved location), if any."""
    target = Path(path).resolve()
    for name, entry in load_manifest().items():
        if isinstance(entry, dict) and isinstance(entry.get("file"), str):
            if (MODELS_DIR / entry["file"]).resolve() == target:
                return name
    return None


def _declared_input_shape(path: Path) -> list[int | str | None]:
    """The first input's declared shape (symbolic dimensions as their names), read by an
    unoptimised onnxruntime session (a model without a manifest entry only)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    opts.log_severity_level = 3
    try:
        sess = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types
        raise ModelError(f"{path}: onnxruntime cannot load the model: {exc}") from None
    return list(sess.get_inputs()[0].shape)


@dataclass(frozen=True)
class Detection:
    class_id: int
    class_name: str
    score: float
    box: tuple[float, float, float, float]  # x1, y1, x2, y2, original-image pixels

    def as_json(self) -> dict[str, Any]:
        return {"class": self.class_name, "score": round(self.score, 5), "box": [round(v, 2) for v in self.box]}


class Detector:
    """See the module docstring. ``head_format=None`` or ``"auto"`` takes it from the manifest."""

    def __init__(
        self,
        model: str | os.PathLike[str] = "detector",
        head_format: str | None = None,
        class_names: list[str] | str | os.PathLike[str] | None = None,
        score_threshold: float = 0.3,
        iou_threshold: float = 0.45,
        threads: int = 2,
        max_detections: int = 100,
        input_hw: tuple[int, int] | list[int] | None = None,
        spinning: bool = False,
        cpus: list[int] | tuple[int, ...] | None = None,
        graph_cache: str | os.PathLike[str] | None = None,
        optimization: str = "all",
    ) -> None:
        entry: dict[str, Any] = {}
        if is_plain_path(model):
            path = model_path(model)
            name = _manifest_name_of(path)
            if name is not None:  # a shipped file given by path: hash-checked, manifest settings
                entry = dict(model_entry(name), _name=name)
                path = model_path(name)
        else:
            entry = dict(model_entry(os.fspath(model)), _name=os.fspath(model))
            path = model_path(os.fspath(model))
        fmt = head_format if head_format not in (None, "", "auto") else entry.get("head")
        if fmt is None:
            raise ModelError(f"{path}: no head format given and the model has no manifest entry; pass one of {', '.join(FORMATS)}")
        if fmt not in FORMATS:
            raise ModelError(f"{path}: unknown head format {fmt!r} (known: {', '.join(FORMATS)})")
        if not 0.0 <= score_threshold <= 1.0 or not 0.0 <= iou_threshold <= 1.0:
            raise ModelError(f"thresholds must be in 0..1, got score {score_threshold}, iou {iou_threshold}")
        self.path = Path(path)
        self.head_format = str(fmt)
        self.score_threshold = float(score_threshold)
        self.iou_threshold = float(iou_threshold)
        self.max_detections = int(max_detections)
        self.cpus = tuple(int(c) for c in (cpus or ()))
        self.session = self._open_session(
            path, entry, input_hw, threads=threads, spinning=spinning, thread_affinity=self.cpus,
            graph_cache=graph_cache, optimization=optimization,
        )
        if len(self.session.output_names) != 1:
            raise ModelError(
                f"{path}: a {fmt} detector must have one output, got {self.session.output_names}"
            )
        self._out_name = self.session.output_names[0]
        shape = self.session.input_shape
        if len(shape) != 4 or (shape[1] != 3 and shape[3] != 3):
            raise ModelError(f"{path}: detector input must be [1, 3, H, W] or [1, H, W, 3], got {list(shape)}")
        self.input_hw = (shape[2], shape[3]) if shape[1] == 3 else (shape[1], shape[2])
        if input_hw is not None and tuple(int(v) for v in input_hw) != self.input_hw:
            raise ModelError(
                f"{path}: the model's input is fixed at {self.input_hw[0]}x{self.input_hw[1]}; "
                f"input_hw {list(input_hw)} does not fit it (only a model with free height/width takes any size)"
            )

        same_format = entry.get("head") == self.head_format
        pre = dict(PREPROCESS[self.head_format])
        if same_format:
            pre.update(entry.get("preprocess", {}))
        self.preprocess = pre
        self.letterbox = Letterbox(self.input_hw, pad_value=int(pre["pad"]), position=str(pre["position"]))

        names = self._class_names(class_names, entry, path)
        options = dict(entry.get("head_options", {})) if same_format else {}
        out_shape = tuple(self.session.outputs[self._out_name].shape)
        self.head = make_head(self.head_format, out_shape, self.input_hw, num_classes=len(names) if names else None, **options)
        n_cls = self.head.num_classes
        if names is None:
            names = load_class_names(COCO80_FILE) if n_cls == 80 else [f"class_{i}" for i in range(n_cls)]
        if len(names) != n_cls:
            raise ModelError(f"{path}: the model has {n_cls} classes but {len(names)} class names were given")
        self.class_names = names

    @staticmethod
    def _open_session(
        path: Path, entry: dict[str, Any], input_hw: tuple[int, int] | list[int] | None, **kwargs: Any
    ) -> OnnxSession:
        """The session, with the input's free height/width (if any) fixed to ``input_hw`` (else
        the manifest's ``input_hw``) through onnxruntime's free-dimension overrides."""
        hw = input_hw if input_hw else entry.get("input_hw")
        if hw is not None:
            if len(hw) != 2 or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in hw):
                raise ModelError(f"{path}: input_hw must be two positive integers [height, width], got {list(hw)}")
            hw = (int(hw[0]), int(hw[1]))
        inputs = entry.get("inputs") or []
        declared = inputs[0].get("shape") if inputs and isinstance(inputs[0], dict) else None
        if declared is None and hw is not None:  # no manifest entry: the file's own declaration
            declared = _declared_input_shape(path)
        dims: dict[str, int] = {}
        if hw is not None and declared is not None and len(declared) == 4:
            hw_axes = (2, 3) if declared[1] == 3 else (1, 2)
            for axis, value in zip(hw_axes, hw, strict=True):
                if isinstance(declared[axis], str):
                    dims[declared[axis]] = value
        return OnnxSession(path, warmup=1, dims=dims or None, **kwargs)

    def pin_calling_thread(self) -> bool:
        """Pin the thread that calls this to ``cpus`` (the detector worker calls it once at its
        start; with ``threads`` = 1 the whole ONNX run happens on that thread). False when
        ``cpus`` is empty or the platform cannot pin threads."""
        from rt.perception.affinity import pin_current_thread

        return pin_current_thread(self.cpus)

    @staticmethod
    def _class_names(
        class_names: list[str] | str | os.PathLike[str] | None, entry: dict[str, Any], path: Path
    ) -> list[str] | None:
        if isinstance(class_names, list):
            return list(class_names)
        if class_names not in (None, ""):
            return load_class_names(class_names)  # type: ignore[arg-type]
        if entry.get("classes"):
            return load_class_names(classes_file(entry["_name"]))
        return None

    @classmethod
    def from_config(cls, models_cfg: Any) -> Detector:
        """Build from the ``[models]`` config section (``cfg.models``)."""
        return cls(
            model=models_cfg.detector,
            head_format=models_cfg.detector_format,
            class_names=models_cfg.detector_classes or None,
            score_threshold=models_cfg.score_threshold,
            iou_threshold=models_cfg.iou_threshold,
            threads=models_cfg.detector_threads or models_cfg.threads,
            input_hw=models_cfg.detector_input_hw or None,
            spinning=models_cfg.detector_spinning,
            cpus=models_cfg.detector_cpus,
            graph_cache=resolve_dir(models_cfg.detector_graph_cache),
        )

    def detect(self, bgr: np.ndarray, window: tuple[int, int, int, int] | None = None) -> list[Detection]:
        """Detections on one H x W x 3 uint8 BGR image, best score first, in its pixels.
        ``window`` (x1, y1, x2, y2 px): run on that part of the image only, scaled up to the
        network input (``rt.perception.detector_zoom``); boxes are still in image pixels."""
        ox = oy = 0
        if window is not None:
            h, w = bgr.shape[:2]
            x1, y1, x2, y2 = (int(v) for v in window)
            if not (0 <= x1 < x2 <= w and 0 <= y1 < y2 <= h):
                raise ValueError(f"detector window {window} is not inside the {w}x{h} image")
            bgr, ox, oy = bgr[y1:y2, x1:x2], x1, y1
        pre = self.preprocess
        info = self.letterbox(bgr, self.session.input, rgb=bool(pre["rgb"]), scale=float(pre["scale"]))
        out = self.session.run()[self._out_name]
        cand = self.head.decode(out, self.score_threshold)
        keep = nms_class_aware(cand.boxes, cand.scores, cand.class_ids, self.iou_threshold, self.max_detections)
        boxes = unletterbox_boxes(cand.boxes[keep].astype(np.float64), info)
        result = []
        for j, i in enumerate(keep):
            c = int(cand.class_ids[i])
            x1, y1, x2, y2 = (float(v) for v in boxes[j])
            result.append(Detection(c, self.class_names[c], float(cand.scores[i]), (x1 + ox, y1 + oy, x2 + ox, y2 + oy)))
        return result
