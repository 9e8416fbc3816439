"""Letterbox resize into preallocated buffers, and the inverse box mapping.

``Letterbox((h, w), pad_value, position)`` scales an image (bilinear, as the YOLOX,
YOLOv5/v8 and NanoDet reference pre-processing do) by
``s = min(h / H, w / W)`` (aspect kept), pastes it at the top-left corner or the
centre of an ``h x w`` canvas filled with ``pad_value`` and writes the canvas into
a model input buffer (NCHW or NHWC float32, BGR or RGB, times ``scale``). A box in
model-input pixels maps back to the original image with ``x = (x' - pad_x) / s``.
All buffers are allocated once per source image size (a few sizes are kept, so a full
frame and a zoomed window of it can alternate: ``rt.perception.detector_zoom``);
steady-state calls allocate nothing large.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rt.errors import InputError

POSITIONS = ("top-left", "center")


@dataclass(frozen=True)
class LetterboxInfo:
    """How an image of ``src_hw`` was placed: canvas = resize(src, s) at (pad_x, pad_y)."""

    scale: float
    pad_x: int
    pad_y: int
    src_hw: tuple[int, int]


class Letterbox:
    """Aspect-preserving resize onto a fixed canvas; see the module docstring."""

    def __init__(self, out_hw: tuple[int, int], pad_value: int = 114, position: str = "top-left") -> None:
        if position not in POSITIONS:
            raise ValueError(f"letterbox position must be one of {POSITIONS}, got {position!r}")
        if not 0 <= int(pad_value) <= 255:
            raise ValueError(f"letterbox pad value must be 0..255, got {pad_value}")
        self.out_h, self.out_w = int(out_hw[0]), int(out_hw[1])
        self.pad_value = int(pad_value)
        self.position = position
        self.canvas = np.full((self.out_h, self.out_w, 3), self.pad_value, dtype=np.uint8)
        self._resized: np.ndarray | None = None
        self._info: LetterboxInfo | None = None
        self._layouts: dict[tuple[int, int], tuple[LetterboxInfo, np.ndarray]] = {}

    def _layout(self, h: int, w: int) -> LetterboxInfo:
        if self._info is not None and self._info.src_hw == (h, w):
            return self._info
        cached = self._layouts.get((h, w))
        if cached is None:
            s = min(self.out_h / h, self.out_w / w)
            nh = min(self.out_h, max(1, int(round(h * s))))
            nw = min(self.out_w, max(1, int(round(w * s))))
            if self.position == "center":
                px, py = (self.out_w - nw) // 2, (self.out_h - nh) // 2
            else:
                px, py = 0, 0
            if len(self._layouts) >= 8:  # a few source sizes alternate (the full frame, a zoomed window)
                self._layouts.clear()
            cached = self._layouts[(h, w)] = (LetterboxInfo(scale=s, pad_x=px, pad_y=py, src_hw=(h, w)),
                                              np.empty((nh, nw, 3), dtype=np.uint8))
        self.canvas[...] = self.pad_value
        self._info, self._resized = cached
        return self._info

    def place(self, bgr: np.ndarray) -> LetterboxInfo:
        """Resize ``bgr`` (H x W x 3 uint8) into ``self.canvas``; returns the placement."""
        if bgr.ndim != 3 or bgr.shape[2] != 3 or bgr.dtype != np.uint8:
            raise InputError(f"expected an H x W x 3 uint8 image, got shape {bgr.shape} dtype {bgr.dtype}")
        h, w = bgr.shape[:2]
        info = self._layout(h, w)
        resized = self._resized
        assert resized is not None
        nh, nw = resized.shape[:2]
        if (nh, nw) == (h, w):
            resized[...] = bgr
        else:
            cv2.resize(bgr, (nw, nh), dst=resized, interpolation=cv2.INTER_LINEAR)
        self.canvas[info.pad_y : info.pad_y + nh, info.pad_x : info.pad_x + nw] = resized
        return info

    def __call__(
        self,
        bgr: np.ndarray,
        out: np.ndarray,
        rgb: bool = False,
        scale: float = 1.0,
    ) -> LetterboxInfo:
        """Letterbox ``bgr`` and write the model input into ``out`` ([1,3,h,w] or [1,h,w,3] float32)."""
        info = self.place(bgr)
        write_tensor(self.canvas, out, rgb=rgb, scale=scale)
        return info


def write_tensor(canvas: np.ndarray, out: np.ndarray, rgb: bool = False, scale: float = 1.0) -> None:
    """Copy an HWC uint8 BGR canvas into ``out`` (NCHW or NHWC, batch 1), optionally RGB and scaled."""
    src = canvas[..., ::-1] if rgb else canvas
    h, w = canvas.shape[:2]
    if out.shape == (1, 3, h, w):
        np.copyto(out[0], src.transpose(2, 0, 1), casting="unsafe")
    elif out.shape == (1, h, w, 3):
        np.copyto(out[0], src, casting="unsafe")
    else:
        raise ValueError(f"input buffer shape {out.shape} does not fit a {h}x{w} canvas")
    if scale != 1.0:
        np.multiply(out, scale, out=out)


def unletterbox_boxes(boxes: np.ndarray, info: LetterboxInfo) -> np.ndarray:
    """Map [N, 4] x1, y1, x2, y2 boxes from canvas pixels to original pixels, in place, clipped."""
    boxes[:, [0, 2]] -= info.pad_x
    boxes[:, [1, 3]] -= info.pad_y
    boxes /= info.scale
    h, w = info.src_hw
    np.clip(boxes[:, 0], 0, w, out=boxes[:, 0])
    np.clip(boxes[:, 2], 0, w, out=boxes[:, 2])
    np.clip(boxes[:, 1], 0, h, out=boxes[:, 1])
    np.clip(boxes[:, 3], 0, h, out=boxes[:, 3])
    return boxes
