"""A demonstration from an RGB-D folder recording (``library build --recording DIR``).

The recording (``rt.camera.folder.FolderSource``, docs/perception.md) is run through
the hand pipeline (``rt.perception.hand_pipeline.HandPipeline``: wrist 3D from depth,
21 world keypoints, handedness), the angle vector (``rt.geometry.hand_angles.
alpha_from_keypoints``, handedness-aware, so the angles are anatomical) and the object
detector + object estimation (``rt.perception.detector.Detector``,
``rt.perception.objects.estimate_object``). Rules:

* a frame counts for the hand when the hand is present and its wrist has a valid
  depth; otherwise the frame is dropped;
* the grasped object is the detection of ``class_name`` (when given) or, otherwise,
  the detected object that comes nearest to the wrist in the whole recording;
* the object is assumed static during the reach (objects on a table, as in the
  paper): its position and size are the medians of its per-frame estimates
  (detections of that class within 0.1 m of the running median), so the occlusion by
  the closing hand near the end does not matter; its reference cloud is the
  estimate with the most points;
* the demonstration's hand is the majority handedness over the hand frames.
"""

from __future__ import annotations

import hashlib
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from rt.errors import CameraEndOfStream, InputError
from rt.gesture.demo_io import MIN_FRAMES, Demonstration

SAME_OBJECT_M = 0.1
CLOUD_POINTS = 600


def demonstration_from_recording(
    path: str | Path,
    pipeline: Any,
    detector: Any,
    class_name: str | None = None,
    alpha_fn: Callable[..., np.ndarray] | None = None,
    estimate_fn: Callable[..., Any] | None = None,
    source_factory: Callable[[Path], Any] | None = None,
) -> Demonstration:
    """Run a folder recording through ``pipeline`` and ``detector`` into a Demonstration."""
    from rt.camera.folder import FolderSource
    from rt.geometry.hand_angles import alpha_from_keypoints
    from rt.perception.objects import estimate_object

    alpha_fn = alpha_fn or alpha_from_keypoints
    estimate_fn = estimate_fn or estimate_object
    folder = Path(path)
    src = (source_factory or FolderSource)(folder)
    src.open()
    t: list[float] = []
    wrist: list[np.ndarray] = []
    alpha: list[np.ndarray] = []
    hands: list[str] = []
    objects: list[tuple[int, str, float, np.ndarray, np.ndarray, np.ndarray]] = []  # frame, class, score, pos, size, pts
    last_t = -np.inf
    try:
        while True:
            try:
                frame = src.read()
            except CameraEndOfStream:
                break
            if frame.timestamp_s <= last_t:
                continue
            last_t = frame.timestamp_s
            hand = pipeline.process(frame.color, frame.depth, frame.intrinsics)
            for det in detector.detect(frame.color):
                if class_name is not None and det.class_name.lower() != class_name.lower():
                    continue
                est = estimate_fn(frame.depth, frame.intrinsics, det.box)
                if est is not None:
                    objects.append(
                        (len(t), det.class_name, det.score, np.array(est.position), np.array(est.size), np.array(est.points))
                    )
            if hand.present and hand.wrist_xyz is not None and np.all(np.isfinite(hand.wrist_xyz)):
                right = hand.handedness != "left"
                alpha.append(np.array(alpha_fn(np.array(hand.world_kp, dtype=np.float64), right), dtype=np.float64))
                wrist.append(np.array(hand.wrist_xyz, dtype=np.float64))
                hands.append("right" if right else "left")
                t.append(float(frame.timestamp_s))
    finally:
        src.close()
    if len(t) < MIN_FRAMES:
        raise InputError(f"{folder}: the hand was found (with depth) in only {len(t)} frames; need {MIN_FRAMES}")
    if not objects:
        what = f"no {class_name!r} object" if class_name else "no object"
        raise InputError(f"{folder}: {what} detected with valid depth in the recording")
    w = np.array(wrist)
    # the grasped object: the given class, or the class of the detection nearest the wrist
    if class_name is None:
        best = None
        for fi, cls, _, pos, _, _ in objects:
            k = min(fi, len(w) - 1)
            dist = float(np.linalg.norm(w[k] - pos))
            if best is None or dist < best[0]:
                best = (dist, cls)
        assert best is not None
        chosen = best[1]
    else:
        chosen = class_name
    mine = [o for o in objects if o[1].lower() == chosen.lower()]
    centre = np.median(np.array([o[3] for o in mine]), axis=0)
    for _ in range(2):
        near = [o for o in mine if np.linalg.norm(o[3] - centre) <= SAME_OBJECT_M]
        if not near:
            break
        centre = np.median(np.array([o[3] for o in near]), axis=0)
    near = near or mine
    size = np.median(np.array([o[4] for o in near]), axis=0)
    pts = max(near, key=lambda o: o[5].shape[0])[5]
    if pts.shape[0] > CLOUD_POINTS:
        pts = pts[np.sort(np.random.default_rng(0).choice(pts.shape[0], CLOUD_POINTS, replace=False))]
    # the recording's identity: a folder's frame index, or the recording file itself (.mcap, .bag)
    source = folder / "frames.jsonl" if folder.is_dir() else folder
    sha = hashlib.sha256(source.read_bytes()).hexdigest() if source.is_file() else ""
    n = len(t)
    return Demonstration(
        class_name=chosen,
        size_m=np.maximum(size, 1e-3),
        hand=Counter(hands).most_common(1)[0][0],
        t=np.array(t),
        wrist=w,
        obj=np.tile(centre, (n, 1)),
        alpha_rad=np.array(alpha),
        cloud_m=pts if pts.shape[0] >= 4 else None,
        source=str(folder),
        sha256=sha,
        frames_dropped=0,
        extra={"recording": True, "object_detections": len(near)},
    )
