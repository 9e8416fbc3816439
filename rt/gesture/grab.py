"""GRAB-format demonstration folders (``library build --grab DIR``, ``--demo-dir DIR``).

A GRAB-format folder (as ``../shared/data/grab_dev``, docs/gesture-library.md) holds

* ``demos/<sequence>.jsonl``: one demonstration per sequence in the project's own
  demonstration format (``rt.gesture.demo_io``);
* ``joints/<sequence>.npy``: float32 [N, 21, 3], the 21 hand joints per frame of the
  same sequence in the same camera frame (metres; standard 21-point order: 0 wrist,
  1-4 thumb, 5-8 index, 9-12 middle, 13-16 ring, 17-20 pinky).

:func:`demonstration_from_joints` rebuilds a sequence from its joints with the
project's own angle code: alpha per frame = ``rt.geometry.hand_angles.
alpha_from_keypoints`` (handedness from the demonstration's header), the wrist =
joint 0; time, object position, class, size and hand come from the demonstration
file (the joints file has none of them). Both files must have the same number of
frames (a JSONL frame with a null field is a frame the joints file also has, so a
demonstration with dropped frames cannot be paired and is refused).
"""

from __future__ import annotations

import hashlib
from dataclasses import replace
from pathlib import Path

import numpy as np

from rt.errors import InputError
from rt.gesture.demo_io import Demonstration, load_demonstration


def demo_files(folder: str | Path) -> list[Path]:
    """The ``*.jsonl`` files of a folder, sorted by name; InputError when there are none."""
    p = Path(folder)
    if not p.is_dir():
        raise InputError(f"{p}: demonstration folder not found")
    files = sorted(p.glob("*.jsonl"))
    if not files:
        raise InputError(f"{p}: no demonstration files (*.jsonl) in the folder")
    return files


def load_joints(path: str | Path) -> np.ndarray:
    """float64 [N, 21, 3] joints of a ``.npy`` file; InputError naming the file and frame."""
    p = Path(path)
    try:
        arr = np.load(p, allow_pickle=False)
    except FileNotFoundError:
        raise InputError(f"{p}: joints file not found") from None
    except (OSError, ValueError) as exc:
        raise InputError(f"{p}: not a readable .npy array ({exc})") from None
    if arr.ndim != 3 or arr.shape[1:] != (21, 3):
        raise InputError(f"{p}: expected joints of shape [N, 21, 3], got {list(arr.shape)}")
    if not np.issubdtype(arr.dtype, np.floating):
        raise InputError(f"{p}: expected floating-point joints, got dtype {arr.dtype}")
    bad = ~np.isfinite(arr)
    if bad.any():
        k, j, c = (int(v) for v in np.argwhere(bad)[0])
        raise InputError(f"{p}: frame {k}: joint {j} coordinate {'xyz'[c]} is not finite")
    return arr.astype(np.float64)


def demonstration_from_joints(joints_path: str | Path, demo_path: str | Path) -> Demonstration:
    """The demonstration of ``demo_path`` with wrist and alpha recomputed from ``joints_path``."""
    from rt.geometry.hand_angles import alpha_from_keypoints

    demo = load_demonstration(demo_path)
    joints = load_joints(joints_path)
    if demo.frames_dropped:
        raise InputError(f"{demo_path}: {demo.frames_dropped} frames with null fields; cannot pair with {joints_path}")
    if joints.shape[0] != demo.n_frames:
        raise InputError(
            f"{joints_path}: {joints.shape[0]} frames, but {demo_path} has {demo.n_frames}; they must describe the same frames"
        )
    right = demo.hand == "right"
    alpha = np.empty((joints.shape[0], 6))
    scratch = np.zeros((5, 3))
    for k in range(joints.shape[0]):
        alpha_from_keypoints(joints[k], right, out=alpha[k], scratch=scratch)
    if not np.all(np.isfinite(alpha)):
        k = int(np.argwhere(~np.isfinite(alpha))[0][0])
        raise InputError(f"{joints_path}: frame {k}: the hand angles are not finite (degenerate joints)")
    sha = hashlib.sha256(Path(joints_path).read_bytes()).hexdigest()
    return replace(
        demo,
        wrist=joints[:, 0, :].copy(),
        alpha_rad=alpha,
        source=str(joints_path),
        sha256=sha,
        extra={**demo.extra, "angles_from": "joints", "demo_file": str(demo_path)},
    )


def load_grab_folder(folder: str | Path, angles: str = "joints") -> list[Demonstration]:
    """Every sequence of a GRAB-format folder, sorted by name.

    ``angles="joints"``: wrist and alpha from ``joints/<sequence>.npy`` by the project's
    angle code (:func:`demonstration_from_joints`); ``angles="demos"``: the
    ``demos/*.jsonl`` files as they are.
    """
    root = Path(folder)
    files = demo_files(root / "demos")
    if angles == "demos":
        return [load_demonstration(f) for f in files]
    if angles != "joints":
        raise ValueError(f"angles must be 'joints' or 'demos', got {angles!r}")
    if not (root / "joints").is_dir():
        raise InputError(f"{root}: no joints/ folder (a GRAB-format folder has demos/ and joints/)")
    return [demonstration_from_joints(root / "joints" / f"{f.stem}.npy", f) for f in files]
