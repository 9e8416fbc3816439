"""Agreement of one detector configuration's detections with a reference's, per image set.

A reference detection is *found* when a test detection of the same class overlaps it with
IoU >= ``iou_min`` (greedy one-to-one matching: reference detections in descending score,
each takes the best-overlapping free test detection). Figures over a set of images:

- ``recall``: found / reference detections; ``recall_confident``: the same over the reference
  detections with score >= ``confident`` (away from the score threshold, where a small score
  change flips a detection in or out);
- ``precision``: matched test detections / test detections;
- ``mean_iou``: mean IoU of the matched pairs (box agreement);
- ``mean_abs_score_diff``: mean |score difference| of the matched pairs.

Used by ``tools/bench_models.py`` to report what a cheaper configuration (smaller input,
other model) costs in detections against the shipped reference, on the real COCO images.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol


class _Det(Protocol):
    class_name: str
    score: float
    box: tuple[float, float, float, float]


def box_iou(a: Sequence[float], b: Sequence[float]) -> float:
    """IoU of two x1, y1, x2, y2 boxes (0 when either is empty)."""
    iw = min(a[2], b[2]) - max(a[0], b[0])
    ih = min(a[3], b[3]) - max(a[1], b[1])
    if iw <= 0 or ih <= 0:
        return 0.0
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return float(inter / union) if union > 0 else 0.0


def match(ref: Sequence[_Det], test: Sequence[_Det], iou_min: float = 0.5) -> list[tuple[int, int, float]]:
    """Greedy one-to-one matches ``(ref index, test index, IoU)`` of same-class detections."""
    used: set[int] = set()
    pairs = []
    for i in sorted(range(len(ref)), key=lambda k: -ref[k].score):
        best, best_iou = -1, iou_min
        for j, t in enumerate(test):
            if j in used or t.class_name != ref[i].class_name:
                continue
            iou = box_iou(ref[i].box, t.box)
            if iou >= best_iou:
                best, best_iou = j, iou
        if best >= 0:
            used.add(best)
            pairs.append((i, best, best_iou))
    return pairs


@dataclass
class Agreement:
    images: int = 0
    reference: int = 0
    reference_confident: int = 0
    test: int = 0
    found: int = 0
    found_confident: int = 0
    iou_sum: float = 0.0
    score_diff_sum: float = 0.0

    def add(self, ref: Sequence[_Det], test: Sequence[_Det], iou_min: float = 0.5, confident: float = 0.5) -> None:
        pairs = match(ref, test, iou_min)
        self.images += 1
        self.reference += len(ref)
        self.reference_confident += sum(1 for d in ref if d.score >= confident)
        self.test += len(test)
        self.found += len(pairs)
        self.found_confident += sum(1 for i, _, _ in pairs if ref[i].score >= confident)
        self.iou_sum += sum(iou for _, _, iou in pairs)
        self.score_diff_sum += sum(abs(ref[i].score - test[j].score) for i, j, _ in pairs)

    def figures(self) -> dict[str, float | int]:
        def ratio(a: float, b: float) -> float:
            return a / b if b else float("nan")

        return {
            "images": self.images,
            "reference": self.reference,
            "test": self.test,
            "recall": ratio(self.found, self.reference),
            "recall_confident": ratio(self.found_confident, self.reference_confident),
            "precision": ratio(self.found, self.test),
            "mean_iou": ratio(self.iou_sum, self.found),
            "mean_abs_score_diff": ratio(self.score_diff_sum, self.found),
        }


def agreement(
    reference: Mapping[str, Sequence[_Det]], test: Mapping[str, Sequence[_Det]], iou_min: float = 0.5,
    confident: float = 0.5,
) -> dict[str, float | int]:
    """``Agreement`` figures over the images of ``reference`` (``test`` must have them all)."""
    acc = Agreement()
    for image, ref in reference.items():
        acc.add(ref, test[image], iou_min, confident)
    return acc.figures()


def expected_found(expected: Mapping[str, set[str]], test: Mapping[str, Sequence[_Det]]) -> tuple[int, int]:
    """(found, total) of the (image, class) pairs in ``expected`` that ``test`` detects."""
    total = sum(len(v) for v in expected.values())
    found = sum(len(classes & {d.class_name for d in test[image]}) for image, classes in expected.items())
    return found, total
