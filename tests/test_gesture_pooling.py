"""Pooled library entries (rt.gesture.pooling) on synthetic demonstrations: disagreeing takes
build, a take that disagrees is rejected, the prior, the alignment, the stored spread, and
the runtime's evaluation of a pooled entry."""

from __future__ import annotations

import gc
import json
import tracemalloc
from dataclasses import replace

import numpy as np
import pytest

from rt.errors import InputError
from rt.gesture.build import build_entries, score_demonstration
from rt.gesture.demo_io import Demonstration, save_demonstration
from rt.gesture.evaluation import LosoData, loso
from rt.gesture.library import GestureLibrary
from rt.gesture.pooling import PoolRules, pool_takes, population, prepare_take, prepare_takes
from rt.gesture.sggm import fit_demonstration, fit_demonstrations
from tools.synth_demos import synth_demonstration

OPEN_DEG = np.array([40.0, 40.0, 40.0, 30.0, 30.0, 30.0])
CLOSE_DEG = np.array([30.0, 30.0, 30.0, 30.0, 10.0, 20.0])


def take(
    name: str,
    offset_deg: float | np.ndarray = 0.0,
    n_move: int = 20,
    d_end: float = 0.12,
    seed: int = 0,
    noise_deg: float = 0.05,
    cls: str = "cyl",
) -> Demonstration:
    """A GRAB-like take: 30 Hz, a minimum-jerk approach from 0.5 m to d_end in n_move frames,
    then 10 still frames; the angles close with the approach (smoothstep of DoC) plus an offset."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_move + 10) / 30.0
    s = np.clip(t / t[n_move - 1], 0.0, 1.0)
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    d = 0.5 - (0.5 - d_end) * s
    wrist = np.column_stack([np.zeros_like(d), np.zeros_like(d), -d])
    alpha_deg = OPEN_DEG + CLOSE_DEG * s[:, None] + offset_deg + rng.normal(0.0, noise_deg, (t.size, 6))
    return Demonstration(cls, np.array([0.05, 0.1, 0.05]), "right", t, wrist, np.zeros((t.size, 3)),
                         np.radians(alpha_deg), source=f"{name}.jsonl")


def pinky_offset(deg: float) -> np.ndarray:
    return np.array([deg, 0, 0, 0, 0, 0], dtype=float)


def test_two_disagreeing_takes_build_with_both_methods():
    """The issue's failure: two takes 30 deg apart on one DOF left the paper's pooled refit with
    'DOF pinky has only 0 inlier frames'. Both methods build now; the pooled entry's spread says
    how far apart the takes are."""
    a, b = take("a", n_move=20, seed=1), take("b", pinky_offset(30.0), n_move=18, seed=2)
    fit = fit_demonstrations([a, b])
    assert all(int(m[:, 0].sum()) >= 10 for m in [np.concatenate(fit.inliers)])
    entry = build_entries([a, b])[0]
    assert entry.fit["method"] == "pooled" and entry.fit["takes_used"] == 2
    at_hold = np.degrees(entry.function.evaluate(entry.d_end))
    assert at_hold[0] == pytest.approx(OPEN_DEG[0] + CLOSE_DEG[0] + 15.0, abs=1.5)  # the mean of the two
    assert entry.spread is not None and entry.spread.takes == 2 and entry.spread.source == "takes"
    rms = np.degrees(entry.spread.rms_rad())
    # two takes 30 deg apart: between-take sd 21.2 deg, x sqrt(1 + 1/2) for a new take = 26 deg
    assert rms[0] == pytest.approx(30.0 / np.sqrt(2) * np.sqrt(1.5), rel=0.1)
    assert np.all(rms[1:] < 2.0)


def test_the_take_that_disagrees_is_rejected_and_named():
    good = [take(f"g{k}", offset_deg=float(k - 1), seed=k) for k in range(3)]
    bad = take("bad", offset_deg=40.0, seed=9)
    entry = build_entries([*good, bad])[0]
    demos = {d["file"]: d for d in entry.provenance["demos"]}
    assert demos["bad.jsonl"]["used"] is False and "disagrees" in demos["bad.jsonl"]["rejected"]
    assert all(demos[f"g{k}.jsonl"]["used"] for k in range(3))
    assert entry.fit["takes"] == 4 and entry.fit["takes_used"] == 3
    assert np.allclose(np.degrees(entry.function.evaluate(entry.d_end)), OPEN_DEG + CLOSE_DEG, atol=1.0)
    kept_all = build_entries([*good, bad], pool=PoolRules(reject_factor=None))[0]
    assert kept_all.fit["takes_used"] == 4
    assert np.degrees(kept_all.function.evaluate(kept_all.d_end))[0] > OPEN_DEG[0] + CLOSE_DEG[0] + 8.0


def test_a_majority_is_always_kept():
    takes = prepare_takes([take("a"), take("b", 20.0, seed=1), take("c", 60.0, seed=2)])
    fit = pool_takes(takes, PoolRules(reject_factor=1.01))
    assert len(fit.used) >= 2 and len(fit.rejected) <= 1


def test_an_unusable_take_is_rejected_with_its_reason_and_alone_it_fails():
    still = take("still")
    still = replace(still, wrist=np.tile(still.wrist[:1], (still.n_frames, 1)))  # no approach
    entry = build_entries([take("a"), take("b", seed=1), still])[0]
    rejected = [d for d in entry.provenance["demos"] if not d["used"]]
    assert [d["file"] for d in rejected] == ["still.jsonl"] and "no approach motion" in rejected[0]["rejected"]
    with pytest.raises(InputError, match="still.jsonl: no approach motion"):
        build_entries([still])
    with pytest.raises(InputError, match="none of the 2 demonstrations"):
        build_entries([still, replace(still, source="still2.jsonl")])


def scattered(scatter_deg: float, step_deg: float = 10.0, classes: str = "abcd") -> list[Demonstration]:
    """Two takes per class, classes step_deg apart, the takes +-scatter_deg around their class."""
    return [take(f"{c}{k}", offset_deg=step_deg * i + (2 * k - 1) * scatter_deg, seed=k, cls=c)
            for i, c in enumerate(classes) for k in range(2)]


def test_prior_shrinks_toward_the_other_entries():
    demos = scattered(8.0)
    rules = PoolRules(prior_k_start=1.0, prior_k_hold=1.0, prior_bandwidth_deg=None)
    with_prior = {e.class_name: e for e in build_entries(demos, pool=rules)}
    without = {e.class_name: e for e in build_entries(demos, pool=PoolRules(prior_k_start=0.0, prior_k_hold=0.0))}
    prior = with_prior["a"].fit["prior"]
    # the other entries' noise ratio: takes 16 deg apart (sigma^2 = 128), means of b, c, d 10 deg apart
    # (variance 100 less 128 / 2): rho = 128 / 36 = 3.6
    assert prior["noise_ratio"] == pytest.approx(128 / 36, rel=0.05)
    own = np.degrees(without["a"].function.evaluate(0.3))
    others = np.mean([np.degrees(without[c].function.evaluate(0.3)) for c in "bcd"], axis=0)
    shrunk = np.degrees(with_prior["a"].function.evaluate(0.3))
    w = 2.0 / (2.0 + prior["noise_ratio"])  # n = 2 takes, k = rho x 1 pseudo-takes
    assert np.allclose(shrunk, others + w * (own - others), atol=0.3)
    assert (prior["groups"], prior["weight_start"], prior["bandwidth_deg"]) == (3, pytest.approx(w, abs=1e-4), None)
    assert sorted(n for n, _ in prior["nearest"]) == ["b", "c", "d"]
    assert all(v == pytest.approx(1 / 3, abs=1e-3) for _, v in prior["nearest"])
    assert without["a"].fit["prior"] is None
    # fewer than prior_min_groups other entries: no prior
    assert build_entries(demos[:6], pool=rules)[0].fit["prior"] is None


def test_consistent_takes_are_trusted_and_single_takes_get_no_prior():
    """Takes that repeat each other closely (rho ~ 0) keep their own mean; without any entry
    of two takes rho cannot be estimated and there is no prior (the paper's one-demo case)."""
    consistent = {e.class_name: e for e in build_entries(scattered(0.2), pool=PoolRules(prior_k_start=4.0, prior_k_hold=4.0))}
    assert consistent["a"].fit["prior"]["noise_ratio"] < 0.01
    assert np.degrees(consistent["a"].function.evaluate(consistent["a"].d_end)) == pytest.approx(
        OPEN_DEG + CLOSE_DEG, abs=0.3)
    singles = build_entries([take(c, offset_deg=10.0 * i, cls=c) for i, c in enumerate("abcde")])
    assert all(e.fit["prior"] is None for e in singles)


def test_prior_bandwidth_weighs_the_entries_that_close_alike():
    """Entries b, c, d are 10, 20, 30 deg from a: with a 5 deg bandwidth the prior of a is
    (almost) b alone; without a bandwidth it is the plain mean of b, c, d."""
    demos = scattered(8.0)
    near = {e.class_name: e for e in build_entries(demos, pool=PoolRules(prior_k_start=2.0, prior_k_hold=2.0,
                                                                         prior_bandwidth_deg=5.0))}
    prior = near["a"].fit["prior"]
    assert prior["nearest"][0][0] == "b" and prior["nearest"][0][1] > 0.99 and prior["bandwidth_deg"] == 5.0
    w = 2.0 / (2.0 + 2.0 * prior["noise_ratio"])
    closed = OPEN_DEG + CLOSE_DEG
    assert np.degrees(near["a"].function.evaluate(near["a"].d_end)) == pytest.approx(closed + (1 - w) * 10.0, abs=0.5)
    with pytest.raises(ValueError, match="prior_bandwidth_deg"):
        PoolRules(prior_bandwidth_deg=0.0)


def test_doc_alignment_keeps_the_closure_where_distance_smears_it():
    """Two takes closing identically in DoC but holding 14 cm apart: aligned in DoC the pooled F
    reaches the closed pose at the mean hold distance; unaligned (raw D) the nearer take is still
    closing there, and F is short of the closed pose."""
    takes = [take("near", d_end=0.07, seed=1), take("far", d_end=0.21, seed=2)]
    doc = build_entries(takes, pool=PoolRules(align="doc"))[0]
    raw = build_entries(takes, pool=PoolRules(align="distance"))[0]
    closed = OPEN_DEG + CLOSE_DEG
    assert doc.d_end == pytest.approx(0.14, abs=0.005)
    err_doc = np.abs(np.degrees(doc.function.evaluate(0.14)) - closed)[:3].max()
    err_raw = np.abs(np.degrees(raw.function.evaluate(0.14)) - closed)[:3].max()
    assert err_doc < 1.0 and err_raw > 1.5 and err_raw > 2 * err_doc


def test_one_take_gets_the_population_spread():
    demos = [take(f"{c}{k}", offset_deg=3.0 * k, seed=k, cls=c) for c in "abcd" for k in range(2)]
    demos.append(take("e0", cls="e"))
    entries = {e.class_name: e for e in build_entries(demos)}
    assert entries["e"].spread is not None and entries["e"].spread.source == "population"
    assert entries["a"].spread is not None and entries["a"].spread.source == "takes+population"
    assert build_entries([take("x")])[0].spread is None  # one take, no population: no spread


def test_paper_method_is_the_papers_single_fit():
    demo = synth_demonstration("cup", 5)
    entry = build_entries([demo], method="paper")[0]
    assert entry.fit["method"] == "paper" and entry.spread is None
    assert np.allclose(entry.function.coeffs, fit_demonstration(demo).coeffs, rtol=0, atol=0)
    with pytest.raises(InputError, match="method"):
        build_entries([demo], method="magic")


def test_spread_round_trip_old_files_load_and_bad_spread_is_named(tmp_path):
    entries = build_entries([take("a"), take("b", pinky_offset(10.0), seed=1)])
    lib = GestureLibrary(entries)
    p = tmp_path / "lib.json"
    lib.save(p)
    doc = json.loads(p.read_text())
    assert doc["version"] == 2 and len(doc["entries"][0]["spread"]["sd_deg"][0]) == 6
    back = GestureLibrary.load(p)
    e, b = lib.entries[0], back.entries[0]
    assert b.spread is not None and e.spread is not None
    assert np.allclose(b.spread.at(0.3), e.spread.at(0.3), atol=np.radians(1e-3))
    assert np.allclose(b.function.coeffs, e.function.coeffs)
    # a version 1 file (no spread) loads as it did
    v1 = dict(doc, version=1, entries=[{k: v for k, v in doc["entries"][0].items() if k != "spread"}])
    p1 = tmp_path / "v1.json"
    p1.write_text(json.dumps(v1))
    old = GestureLibrary.load(p1)
    assert old.version == 1 and old.entries[0].spread is None
    for mutate, expected in (
        (lambda s: s.__setitem__("sd_deg", s["sd_deg"][:-1]), "entries[0].spread.sd_deg"),
        (lambda s: s.__setitem__("d_m", s["d_m"][::-1]), "entries[0].spread.d_m: distances must increase"),
        (lambda s: s["sd_deg"][0].__setitem__(0, -1.0), "spreads must be >= 0"),
        (lambda s: s.__setitem__("source", "guess"), "entries[0].spread.source"),
    ):
        bad = json.loads(p.read_text())
        mutate(bad["entries"][0]["spread"])
        pb = tmp_path / "bad.json"
        pb.write_text(json.dumps(bad))
        with pytest.raises(InputError, match=expected.replace("[", r"\[").replace("]", r"\]")):
            GestureLibrary.load(pb)


def test_pooled_entry_lookup_and_evaluate_into_allocate_nothing(tmp_path):
    p = tmp_path / "lib.json"
    GestureLibrary(build_entries([take("a"), take("b", seed=1)])).save(p)
    lib = GestureLibrary.load(p)
    res = lib.lookup("CYL", size_m=np.array([0.05, 0.1, 0.05]))
    assert not res.is_default and res.entry.spread is not None
    f = res.entry.function
    out = np.empty(6)
    f.evaluate_into(0.3, out)  # compiled

    def grown(n: int) -> int:
        gc.collect()
        tracemalloc.start()
        before = tracemalloc.take_snapshot()
        for k in range(n):
            f.evaluate_into(0.1 + k * 2e-4 / (n / 2000), out)
        after = tracemalloc.take_snapshot()
        tracemalloc.stop()
        return sum(s.size_diff for s in after.compare_to(before, "filename") if "sggm" in str(s.traceback))

    # what is live at the snapshot (the last call's frame) does not grow with the number of calls
    small, large = grown(2000), grown(20000)
    assert large <= small and large < 1024
    assert np.allclose(out, f.evaluate(0.1 + 19999 * 2e-5))


def test_loso_is_library_build_then_library_eval():
    """The LOSO code path (cached takes) gives the figures that build_entries + score_demonstration give."""
    demos = [synth_demonstration(name, seed) for name in ("cup", "fork", "apple", "bowl") for seed in (1, 2, 3)]
    res = loso(LosoData(demos), methods=("pooled", "single", "pooled_paper"))
    cup = next(o for o in res["objects"] if o["class"] == "cup")
    cups = [d for d in demos if d.class_name == "cup"]
    pooled, paper, single = [], [], []
    for t in cups:
        rest = [d for d in demos if d is not t]
        pooled.append(score_demonstration(GestureLibrary(build_entries(rest)), t)["rmse_deg"])
        paper.append(score_demonstration(GestureLibrary(build_entries(rest, method="paper")), t)["rmse_deg"])
        one = []
        for o in cups:
            if o is not t:
                lib = GestureLibrary(build_entries([d for d in demos if d.class_name != "cup"] + [o]))
                one.append(score_demonstration(lib, t)["rmse_deg"])
        single.append(np.mean(one))
    assert cup["rmse_deg"]["pooled"] == pytest.approx(np.mean(pooled), rel=1e-9)
    assert cup["rmse_deg"]["pooled_paper"] == pytest.approx(np.mean(paper), rel=1e-9)
    assert cup["rmse_deg"]["single"] == pytest.approx(np.mean(single), rel=1e-9)
    assert res["builds"]["pooled"] == {"total": 12, "failed": 0}


def test_prepare_take_mirrors_other_hand(tmp_path):
    a = take("a")
    left = replace(a, hand="left", wrist=a.wrist * np.array([-1.0, 1.0, 1.0]))
    ta, tl = prepare_take(a), prepare_take(left)
    assert tl.demo.hand == "right" and np.allclose(ta.curve, tl.curve)
    pop = population([[ta], [tl]])
    assert pop is not None and pop.groups == 2 and pop.between_var is None
    save_demonstration(a, tmp_path / "a.jsonl")  # an in-memory take is a valid file too
