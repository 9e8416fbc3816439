"""Depth proposals: objects on the table plane from the depth alone (rt.perception.depth_proposals)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from rt.camera.base import Frame, Intrinsics
from rt.errors import InputError
from rt.perception.depth_proposals import PROPOSAL_CLASS, DepthProposer
from rt.perception.detector_path import DetectorPath

INTR = Intrinsics(640, 480, 385.0, 385.0, 319.5, 239.5)
PITCH = math.radians(50.0)  # the head camera looks down at the table
UP = np.array([0.0, -math.cos(PITCH), -math.sin(PITCH)])  # the table's normal, camera frame
E1 = np.array([1.0, 0.0, 0.0])  # across the table
E2 = np.cross(UP, E1)  # along the table, away from the user
E2 /= np.linalg.norm(E2)
if E2[2] < 0:
    E2 = -E2
H_CAM = 0.55  # the camera above the table (m)


@dataclass(frozen=True)
class Block:
    a: float  # across (m)
    b: float  # along (m), from the camera's foot on the table
    sa: float
    sb: float
    h: float  # height (m): a plate at this height (the top the head camera sees)


def _depth(blocks: list[Block], cut_left: bool = False) -> np.ndarray:
    """uint16 depth (mm) of the table plane and the blocks' tops."""
    v, u = np.mgrid[0:INTR.height, 0:INTR.width].astype(np.float64)
    rays = np.stack([(u - INTR.ppx) / INTR.fx, (v - INTR.ppy) / INTR.fy, np.ones_like(u)], axis=-1)
    nr = rays @ UP
    z = np.full(u.shape, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -H_CAM / nr
        z = np.where(t > 0, t, np.inf)  # rays @ [.., z = 1]: t is the depth
        for blk in blocks:
            tb = (blk.h - H_CAM) / nr
            q = rays * tb[..., None]
            a, b = q @ E1, q @ E2
            inside = (tb > 0) & (np.abs(a - blk.a) < blk.sa / 2) & (np.abs(b - blk.b) < blk.sb / 2)
            z = np.where(inside & (tb < z), tb, z)
    out = np.where(np.isfinite(z) & (z < 4.0), np.round(z * 1000.0), 0).astype(np.uint16)
    if cut_left:
        out[:, :2] = 0
    return out


def _pixel(a: float, b: float, h: float) -> tuple[float, float]:
    p = -H_CAM * UP + a * E1 + b * E2 + h * UP
    return INTR.fx * p[0] / p[2] + INTR.ppx, INTR.fy * p[1] / p[2] + INTR.ppy


def _inside(box: tuple[float, float, float, float], uv: tuple[float, float]) -> bool:
    return box[0] <= uv[0] <= box[2] and box[1] <= uv[1] <= box[3]


CUP = Block(-0.10, 0.62, 0.08, 0.08, 0.10)
MOUSE = Block(0.12, 0.55, 0.06, 0.10, 0.04)


def _grid(depth: np.ndarray, step: int = 8) -> np.ndarray:
    return depth[::step, ::step]


def test_two_objects_on_a_table_are_proposed_where_they_stand() -> None:
    p = DepthProposer()
    props = p.propose(_grid(_depth([CUP, MOUSE])), INTR)
    assert len(props) == 2
    assert p.last_plane is not None and float(p.last_plane[:3] @ UP) > 0.999
    assert abs(p.last_plane[3] - H_CAM) < 0.01
    by_height = sorted(props, key=lambda q: q.height_m)
    for prop, blk in zip(by_height, (MOUSE, CUP), strict=True):
        assert _inside(prop.box, _pixel(blk.a, blk.b, blk.h)), (prop, blk)
        assert abs(prop.height_m - blk.h) < 0.015
        assert prop.footprint_m < max(blk.sa, blk.sb) + 0.03


def test_what_is_not_an_object_is_dropped_and_counted() -> None:
    p = DepthProposer()
    assert p.propose(_grid(_depth([Block(0.0, 0.6, 0.06, 0.06, 0.01)])), INTR) == []  # 1 cm: table noise
    bar = Block(0.0, 0.6, 0.40, 0.05, 0.08)  # longer than max_footprint_m: an arm lying on the table
    assert p.propose(_grid(_depth([bar])), INTR) == [] and p.dropped["footprint"] == 1
    edge = Block(-0.62, 0.6, 0.10, 0.10, 0.08)  # cut by the image's left edge
    assert p.propose(_grid(_depth([edge])), INTR) == [] and p.dropped["border"] >= 1
    wall = np.full((60, 80), 900, np.uint16)  # a wall facing the camera: no table plane
    assert p.propose(wall, INTR) == [] and p.last_plane is None


def test_the_hand_and_the_detectors_boxes_are_not_proposed_again() -> None:
    depth = _depth([CUP, MOUSE])
    p = DepthProposer()
    u, v = _pixel(CUP.a, CUP.b, CUP.h)
    props = p.propose(_grid(depth), INTR, boxes=[(u - 30, v - 30, u + 30, v + 30)])
    assert len(props) == 1 and _inside(props[0].box, _pixel(MOUSE.a, MOUSE.b, MOUSE.h))
    assert p.dropped["detected"] == 1
    wrist = -H_CAM * UP + CUP.a * E1 + CUP.b * E2 + (CUP.h + 0.05) * UP  # 5 cm above the cup's top
    props = p.propose(_grid(depth), INTR, wrist=wrist)
    assert len(props) == 1 and p.dropped["hand"] == 1
    far = wrist + 0.5 * UP
    assert len(p.propose(_grid(depth), INTR, wrist=far)) == 2
    assert len(p.propose(_grid(depth), INTR, wrist=np.full(3, np.nan))) == 2  # no wrist seen yet: no hand rule


def test_proposals_are_deterministic() -> None:
    g = _grid(_depth([CUP, MOUSE]))
    assert DepthProposer().propose(g, INTR) == DepthProposer().propose(g.copy(), INTR)


def test_bad_settings_and_input_are_named() -> None:
    with pytest.raises(InputError, match="step"):
        DepthProposer(step=0)
    with pytest.raises(InputError, match="min_height_m"):
        DepthProposer(min_height_m=0.3, max_height_m=0.2)
    with pytest.raises(InputError, match="2-D"):
        DepthProposer().propose(np.zeros((4, 4, 2), np.uint16), INTR)


class _Blind:
    """Stands in for the detector in this unit test only: it finds nothing."""

    def detect(self, bgr: np.ndarray) -> list:
        return []


def test_the_detector_path_estimates_a_proposal_like_a_detection() -> None:
    depth = _depth([CUP])
    frame = Frame(0, 0.0, np.zeros((480, 640, 3), np.uint8), depth, INTR)
    path = DetectorPath(_Blind(), proposals=DepthProposer(), proposal_every=2, proposal_score=0.15)
    found = path(frame)
    assert len(found) == 1 and found[0].class_name == PROPOSAL_CLASS and found[0].score == 0.15
    top = -H_CAM * UP + CUP.a * E1 + CUP.b * E2 + CUP.h * UP
    off = found[0].xyz - top
    assert math.hypot(off @ E1, off @ E2) < 0.02  # on the block's axis (the scene is its top alone: no height)
    assert path(frame) == []  # every 2nd run
    assert len(path(frame)) == 1 and path.proposed == 2
    blind = DetectorPath(_Blind())
    assert blind(frame) == [] and blind.proposals is None


def test_proposals_stop_when_the_pipeline_no_longer_wants_them() -> None:
    frame = Frame(0, 0.0, np.zeros((480, 640, 3), np.uint8), _depth([CUP]), INTR)
    path = DetectorPath(_Blind(), proposals=DepthProposer(), proposal_every=1)
    wanted = [True]
    path.proposals_wanted = lambda: wanted[0]
    assert len(path(frame)) == 1
    wanted[0] = False  # committed: the proposals could not change the decision any more
    assert path(frame) == [] and path.proposals.runs == 1
