"""Stable object ids (rt.session.trial.ObjectIds): one object named by several classes, and
the hand guard that keeps an object's position while the hand covers its box."""

from __future__ import annotations

import numpy as np

from rt.rigs.base import FoundObject
from rt.session.trial import ObjectIds

SIZE = np.array([0.1, 0.1, 0.1])


def _f(cls: str, xyz: tuple[float, float, float], score: float = 0.5) -> FoundObject:
    return FoundObject(cls, np.array(xyz), SIZE, (0.0, 0.0, 10.0, 10.0), score)


def test_same_class_keeps_its_id_and_a_second_one_gets_a_new_id() -> None:
    ids = ObjectIds()
    a = ids.assign([_f("cup", (0.0, 0.0, 0.8))])
    b = ids.assign([_f("cup", (0.01, 0.0, 0.8)), _f("cup", (0.3, 0.0, 0.8))])
    assert a[0].id == "cup" and [o.id for o in b] == ["cup", "cup#2"]
    assert len(ids.known) == 2


def test_one_object_named_by_two_classes_is_one_object_with_the_class_of_most_evidence() -> None:
    ids = ObjectIds(prefer=["bowl"])
    ids.assign([_f("orange", (0.0, 0.0, 0.8), 0.4)])
    ids.assign([_f("orange", (0.0, 0.0, 0.8), 0.4)])
    assert [(o.id, o.class_name) for o in ids.known] == [("orange", "orange")]
    # a bowl at the same place: 2 x 0.45 (a library class) beats 0.8
    ids.assign([_f("bowl", (0.01, 0.0, 0.8), 0.45)])
    assert [(o.id, o.class_name) for o in ids.known] == [("orange", "bowl")] and ids.reclassified == 1
    ev = ids.evidence("orange")
    assert abs(ev["orange"] - 0.8) < 1e-9 and abs(ev["bowl"] - 0.9) < 1e-9
    # both names for one box in one run: one object, the evidence grows
    out = ids.assign([_f("bowl", (0.0, 0.0, 0.8), 0.5), _f("orange", (0.0, 0.0, 0.8), 0.3)])
    assert len(out) == 1 and len(ids.known) == 1 and ids.known[0].class_name == "bowl"
    # another class farther than merge_m is another object
    ids.assign([_f("apple", (0.2, 0.0, 0.8))])
    assert sorted(o.class_name for o in ids.known) == ["apple", "bowl"]


def test_merge_off_keeps_every_class_apart() -> None:
    ids = ObjectIds(merge_m=0.0)
    ids.assign([_f("orange", (0.0, 0.0, 0.8))])
    ids.assign([_f("bowl", (0.0, 0.0, 0.8))])
    assert sorted(o.id for o in ids.known) == ["bowl", "orange"]


def test_the_hand_guard_keeps_a_position_the_hand_would_corrupt() -> None:
    ids = ObjectIds(guard_m=0.4, jump_m=0.04)
    ids.assign([_f("mouse", (0.0, 0.0, 0.85))])
    far = np.array([0.0, 0.2, 0.3])  # 0.6 m away: estimates are taken
    ids.assign([_f("mouse", (0.0, 0.0, 0.80))], wrist=far)
    assert ids.known[0].xyz[2] == 0.80 and ids.held_updates == 0
    near = np.array([0.0, 0.1, 0.55])  # within 0.4 m: a 0.1 m jump toward the camera is refused
    out = ids.assign([_f("mouse", (0.0, 0.03, 0.70))], wrist=near)
    assert out[0].xyz == (0.0, 0.0, 0.80) and ids.held_updates == 1 and ids.last_held == ["mouse"]
    # a small correction is still taken
    ids.assign([_f("mouse", (0.0, 0.0, 0.79))], wrist=near)
    assert ids.known[0].xyz[2] == 0.79 and ids.last_held == []
    # no wrist (tracking lost) or guard off: every estimate is taken
    ids.assign([_f("mouse", (0.0, 0.0, 0.70))], wrist=np.array([np.nan, 0.0, 0.0]))
    assert ids.known[0].xyz[2] == 0.70
    off = ObjectIds(guard_m=0.0)
    off.assign([_f("mouse", (0.0, 0.0, 0.85))])
    off.assign([_f("mouse", (0.0, 0.0, 0.70))], wrist=near)
    assert off.known[0].xyz[2] == 0.70
