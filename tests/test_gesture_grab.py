"""Gesture libraries from real human grasps (../shared/data/grab_dev, GRAB subject s1).

Skips with a reason when ../shared/data is absent; fails under REQUIRE_SHARED_DATA=1.
Nothing from the data is copied here: the assertions are properties (every build
succeeds, the joints give the demonstration's angles, pooling beats the mean pose), not
numbers taken from the files.
"""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from rt.cli import main
from rt.gesture.build import build_entries, group_demonstrations, pooled_entry
from rt.gesture.demo_io import load_demonstration
from rt.gesture.evaluation import LosoData, loso
from rt.gesture.grab import demonstration_from_joints, load_grab_folder
from rt.gesture.pooling import prepare_takes
from rt.gesture.sggm import fit_demonstrations
from tests.conftest import shared_path


@pytest.fixture(scope="module")
def grab_demos() -> list:
    folder = shared_path("grab_dev", "demos")
    return [load_demonstration(p) for p in sorted(folder.glob("*.jsonl"))]


def test_every_pooled_build_of_real_demonstrations_succeeds(grab_demos):
    """Every subset of two or more sequences of every object: the pooled method always builds
    (and keeps a majority); the paper's pooled fit builds for every pair."""
    groups = group_demonstrations(grab_demos)
    assert sum(len(g) >= 2 for g in groups) >= 10
    n = 0
    for g in groups:
        takes = prepare_takes(g)
        assert all(t.usable for t in takes), [t.error for t in takes if not t.usable]
        for k in range(2, len(g) + 1):
            for idx in itertools.combinations(range(len(g)), k):
                e = pooled_entry([g[i] for i in idx], [takes[i] for i in idx])
                assert e.fit["takes_used"] >= (k + 1) // 2 and e.spread is not None
                n += 1
        for a, b in itertools.combinations(g, 2):
            fit = fit_demonstrations([a, b])
            assert all(int(m.sum()) >= 10 for m in np.concatenate(fit.inliers).T)
    assert n > 100


def test_joints_give_the_demonstrations_angles():
    """joints/*.npy through the project's alpha_from_keypoints reproduce the demos' alpha_deg
    (written by the same code, rounded to 0.001 deg) and wrist (joint 0)."""
    root = shared_path("grab_dev")
    files = sorted((root / "demos").glob("*.jsonl"))
    for f in files[::7]:
        demo = load_demonstration(f)
        rebuilt = demonstration_from_joints(root / "joints" / f"{f.stem}.npy", f)
        assert rebuilt.n_frames == demo.n_frames and rebuilt.class_name == demo.class_name
        assert np.abs(np.degrees(rebuilt.alpha_rad - demo.alpha_rad)).max() < 0.01
        assert np.abs(rebuilt.wrist - demo.wrist).max() < 1e-4
        assert rebuilt.extra["angles_from"] == "joints"


def test_loso_on_real_grasps(grab_demos):
    """LOSO on grab_dev: no build fails, the pooled library beats the object's mean pose held
    constant, and the stored spread is of the size of the held-out deviation (within 2x)."""
    res = loso(LosoData(grab_demos), methods=("mean_pose", "pooled"))
    assert res["builds"]["pooled"]["failed"] == 0 and res["builds"]["pooled"]["total"] > 50
    assert res["median_rmse_deg"]["pooled"] < res["median_rmse_deg"]["mean_pose"]
    assert res["mean_rmse_deg"]["pooled"] < res["mean_rmse_deg"]["mean_pose"]
    assert 0.5 < res["spread"]["median_z_rms"] < 2.0
    assert all(o["rmse_deg"]["pooled"] is not None for o in res["objects"])


def test_library_build_from_the_grab_folder(tmp_path, capsys):
    root = shared_path("grab_dev")
    out = tmp_path / "grab.json"
    assert main(["library", "build", "--grab", str(root), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    classes = {d.class_name for d in load_grab_folder(root, angles="demos")}
    assert {e["class"] for e in summary["entries"]} == classes
    several = [e for e in summary["entries"] if e["demos"] >= 2]
    assert several and all(e["spread_rms_deg"] is not None and e["method"] == "pooled" for e in several)
    assert main(["library", "show", str(out)]) == 0
    shown = capsys.readouterr().out
    assert "format version 2" in shown and "spread (deg, RMS over D" in shown
    assert main(["library", "build", "--demo-dir", str(root / "demos"), "--method", "paper",
                 "--out", str(tmp_path / "paper.json")]) == 0
    assert len(build_entries(load_grab_folder(root, angles="demos")[:3], method="paper")) >= 1
