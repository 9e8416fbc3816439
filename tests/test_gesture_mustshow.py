"""Must show: F fitted to one noisy synthetic demonstration (a known non-polynomial closure)
scores R^2 >= 0.97 and RMSE <= 2 deg on a second, independently varied and noised one."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from rt.gesture.build import build_entries, score_demonstration
from rt.gesture.library import GestureLibrary, default_library_path
from tools.synth_demos import OBJECTS, synth_demonstration, write_demos


@pytest.mark.parametrize("name", OBJECTS)
def test_second_demonstration_scores(name):
    i = OBJECTS.index(name)
    for trial in range(3):
        train = synth_demonstration(name, seed=1000 * trial + i)
        test = synth_demonstration(name, seed=1000 * trial + i + 50)  # other variation, noise, outliers
        lib = GestureLibrary(build_entries([train]))
        res = score_demonstration(lib, test)
        assert res["r2"] >= 0.97, res
        assert res["rmse_deg"] <= 2.0, res
        assert min(d["r2"] for d in res["per_dof"]) > 0.9


def test_the_fit_is_not_the_closure_model_itself():
    """The closure is not a quartic: without noise the fit residual is clearly non-zero."""
    demo = synth_demonstration("bottle", seed=3, noise_deg=0.0, outliers=False)
    entry = build_entries([demo])[0]
    assert max(entry.fit["rmse_deg"]) > 0.1


def test_shipped_library_is_what_the_tool_builds(tmp_path, monkeypatch):
    """rt/gesture/data/default_library.json == tools/synth_demos.py output (no stale data file)."""
    from rt.cli import main

    monkeypatch.setenv("SOURCE_DATE_EPOCH", "0")
    paths = write_demos(tmp_path / "demos", per_object=3, seed=0, noise_deg=1.0)
    out = tmp_path / "lib.json"
    argv = ["library", "build", "--method", "paper", "--out", str(out)]  # as tools/synth_demos.py builds it
    for p in paths:
        argv += ["--demo", str(p)]
    assert main(argv) == 0
    built = json.loads(out.read_text())["entries"]
    shipped = json.loads(default_library_path().read_text())["entries"]
    assert [e["class"] for e in built] == [e["class"] for e in shipped]
    for b, s in zip(built, shipped, strict=True):
        assert np.allclose(b["coefficients_deg"], s["coefficients_deg"], rtol=1e-9, atol=1e-9), b["class"]
        assert b["d_range_m"] == pytest.approx(s["d_range_m"])
        assert [d["sha256"] for d in b["provenance"]["demos"]] == [d["sha256"] for d in s["provenance"]["demos"]]
        assert [d["file"] for d in b["provenance"]["demos"]] == [d["file"] for d in s["provenance"]["demos"]]
    assert shipped[0]["provenance"]["demos"][0]["file"] == os.path.basename(paths[0])
