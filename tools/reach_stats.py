"""Statistics of real reaches for the SIL reach model (``rt/sim/reach_stats.py``).

Reads the real data in ``../shared/data`` (never copied into the repository; only the
numbers printed here are kept, in ``rt/sim/reach_stats.py`` with this provenance):

* ``kinesis/rtgData.txt`` (45 reach-to-grasp trials of one subject, Optotrak, ~85 Hz,
  mm; MIT licence). Frame: the eyes at the origin (eyeR x = +30.5 mm), x right, y up,
  z forward negative (the object at AbsDepth = -350 mm). Hand = midpoint of the index
  and thumb tips. Row 1 of each trial is a stale sample (skipped); ``time`` is the
  per-frame interval, ``globalTime`` the running time (ms). Movement onset / offset:
  the smoothed speed (5-sample mean) crosses 5 % of its peak. Gives the time course:
  duration, the speed profile's shape, the horizontal bow of a whole reach from rest
  (how it swings in from the side) and where along the path it peaks, start scatter.
* ``grab_dev/reach_trials.jsonl`` (GRAB s1, one real wrist path per sequence, cut to the
  last 0.40 m of the approach; level head-camera frame, y down; non-commercial research
  data). Gives the approach phase: the arc above the chord (the hand comes down onto the
  object), the horizontal bow of the approach, its initial heading against the chord,
  and where the wrist stops relative to the object (right of / short of / above it, in
  the start-to-object frame).

Speed-profile shape: v(tau) ~ tau^a (1 - tau)^b, integers a, b >= 2 (zero velocity and
acceleration at both ends, as the minimum-jerk model; minimum jerk is a = b = 2),
least squares against the mean normalised kinesis profile. The best unconstrained
integer fit is printed too.

    .venv/bin/python tools/reach_stats.py [--data ../shared/data] [--write rt/sim/reach_stats.py] [--json]
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import sys
from collections import defaultdict
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rt.sim.path_stats import path_stats

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
ONSET_FRAC = 0.05
GRID = np.linspace(0.0, 1.0, 51)


def _kinesis_trials(path: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """(t s, hand xyz m) per trial, the stale first row dropped."""
    with open(path, encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh, delimiter="\t"))
    by_trial: dict[int, list[dict[str, str]]] = defaultdict(list)
    for r in rows:
        by_trial[int(r["trialN"])].append(r)
    out = []
    for k in sorted(by_trial):
        rr = by_trial[k][1:]
        t = np.array([float(r["globalTime"]) for r in rr]) / 1000.0
        ix = np.array([[float(r[c]) for c in ("indexXraw", "indexYraw", "indexZraw")] for r in rr])
        th = np.array([[float(r[c]) for c in ("thumbXraw", "thumbYraw", "thumbZraw")] for r in rr])
        out.append((t, (ix + th) / 2000.0))
    return out


def _movement(t: np.ndarray, p: np.ndarray) -> tuple[int, int, int, np.ndarray]:
    """(onset, peak, offset) indices and the smoothed speed."""
    v = np.r_[0.0, np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)]
    vs = np.convolve(v, np.ones(5) / 5.0, "same")
    ip = int(np.argmax(vs[: len(vs) // 2 + 40]))  # the reach out, not the return
    on, off = ip, ip
    while on > 0 and vs[on] > ONSET_FRAC * vs[ip]:
        on -= 1
    while off < len(vs) - 1 and vs[off] > ONSET_FRAC * vs[ip]:
        off += 1
    return on, ip, off, vs


def kinesis_stats(path: Path) -> dict[str, Any]:
    dur, tpk, profiles, bow, bow_at, starts, bow3, chord_h, rise = [], [], [], [], [], [], [], [], []
    for t, p in _kinesis_trials(path):
        on, ip, off, vs = _movement(t, p)
        tt = t[on:off + 1] - t[on]
        T = float(tt[-1])
        dur.append(T)
        tpk.append(float((t[ip] - t[on]) / T))
        profiles.append(np.interp(GRID, tt / T, vs[on:off + 1] / vs[ip]))
        P = p[on:off + 1]
        starts.append(P[0])
        q = P - P[0]
        ch = np.array([q[-1, 0], 0.0, q[-1, 2]])  # horizontal chord (y up)
        L = float(np.linalg.norm(ch))
        a = ch / L
        right = np.array([-a[2], 0.0, a[0]])  # z points backward: right of a seen from above
        lat = q @ right
        i = int(np.argmax(np.abs(lat)))
        bow.append(float(lat[i] / L))
        bow_at.append(float((q[i] @ a) / L))
        bow3.append(float(lat[i] / np.linalg.norm(q[-1])))
        chord_h.append(L)
        rise.append(float(q[-1, 1]))  # y up
    mean_profile = np.mean(profiles, axis=0)

    def sse(a: int, b: int) -> float:
        f = GRID**a * (1.0 - GRID) ** b
        return float(np.sum((f / f.max() - mean_profile) ** 2))

    smooth = min(itertools.product(range(2, 8), range(2, 12)), key=lambda ab: sse(*ab))
    free = min(itertools.product(range(1, 8), range(1, 12)), key=lambda ab: sse(*ab))
    st = np.array(starts)
    return {
        "trials": len(dur),
        "duration_s": {"mean": float(np.mean(dur)), "sd": float(np.std(dur)), "min": float(np.min(dur)),
                       "max": float(np.max(dur))},
        "peak_time_frac": {"mean": float(np.mean(tpk)), "sd": float(np.std(tpk))},
        "profile_ab": list(smooth), "profile_sse": sse(*smooth), "profile_ab_free": list(free),
        "profile_sse_free": sse(*free), "minimum_jerk_sse": sse(2, 2),
        "mean_profile": [round(float(v), 3) for v in mean_profile[::5]],
        "bow_frac": {"mean": float(np.mean(bow)), "sd": float(np.std(bow))},
        "bow_peak_progress": float(np.mean(bow_at)),
        "bow_frac_of_3d_chord": {"mean": float(np.mean(bow3)), "sd": float(np.std(bow3))},
        "chord_m": {"horizontal": float(np.mean(chord_h)), "rise": float(np.mean(rise))},
        "start_sd_m": {"lateral": float(st[:, 0].std()), "depth": float(st[:, 2].std())},
    }


def grab_sequences(path: Path) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    """(source, wrist (n, 4): t x y z, intended object's centre) of every grab_dev sequence once
    (the file repeats each path at every spacing)."""
    seen: set[str] = set()
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if not line.strip():
                continue
            r = json.loads(line)
            src = r.get("source") or json.dumps(r["wrist"][:2])
            if src in seen:
                continue
            seen.add(src)
            yield (src, np.array(r["wrist"], dtype=float),
                   np.array(next(x["xyz"] for x in r["objects"] if x["id"] == r["intended"]), dtype=float))


def grab_stats(path: Path) -> dict[str, Any]:
    lift, bow, heading, end, names, lat_w, lat_r2 = [], [], [], [], [], [], []
    for src, wrist, o in grab_sequences(path):
        P = wrist[:, 1:4]
        q = P - P[0]
        ch = q[-1]
        chh = np.array([ch[0], 0.0, ch[2]])
        L = float(np.linalg.norm(chh))
        a = chh / L
        right = np.array([a[2], 0.0, -a[0]])  # y down: right of a seen from above
        lat = q @ right
        bow.append(float(lat[int(np.argmax(np.abs(lat)))] / L))
        c3 = ch / np.linalg.norm(ch)
        dev = q - np.outer(q @ c3, c3)
        lift.append(float(np.max(-dev[:, 1]) / np.linalg.norm(ch)))  # above the chord (y down)
        i = int(np.flatnonzero(np.linalg.norm(q[:, [0, 2]], axis=1) >= 0.05)[0])
        heading.append(math.degrees(math.atan2(q[i] @ right, q[i] @ a)))
        ao = o - P[0]
        ao = np.array([ao[0], 0.0, ao[2]]) / math.hypot(ao[0], ao[2])
        ro = np.array([ao[2], 0.0, -ao[0]])
        off = P[-1] - o
        end.append([off @ ro, off @ ao, -off[1]])
        names.append(src.split("_")[0])
        ps = path_stats(wrist[:, 0], P, o)
        lat_w.append(ps["lateral_w"])
        lat_r2.append(ps["lateral_r2"])
    E = np.array(end)
    cls = np.array(names)
    res = np.concatenate([E[cls == c] - E[cls == c].mean(axis=0) for c in sorted(set(names))])
    within = np.sqrt((res**2).sum(axis=0) / (len(res) - len(set(names))))
    return {
        "sequences": len(bow), "objects": len(set(names)),
        "lift_frac": {"mean": float(np.mean(lift)), "sd": float(np.std(lift))},
        "bow_frac": {"mean": float(np.mean(bow)), "sd": float(np.std(bow))},
        "initial_heading_deg": {"mean": float(np.mean(heading)), "sd": float(np.std(heading))},
        "lateral_w": {"mean": [float(x) for x in np.mean(lat_w, axis=0)],
                      "cov": [[float(x) for x in row] for row in np.cov(np.array(lat_w).T)],
                      "r2_median": float(np.median(lat_r2))},
        "stop_offset_m": {k: {"mean": float(E[:, i].mean()), "sd": float(E[:, i].std()), "within_object_sd": float(within[i])}
                          for i, k in enumerate(("right", "along", "up"))},
    }


MODULE = '''"""Statistics of real reaches behind the SIL's "human" reach model (``rt.sim.reach``).

GENERATED by ``tools/reach_stats.py --write rt/sim/reach_stats.py`` from the real data in
../shared/data (the data are not in this repository; only these numbers are). See that
script for the exact definitions and docs/sim.md ("Reach model") for how they are used.

kinesis/rtgData.txt ({k_trials} trials, one subject, full reaches from rest):
  duration (5 % of peak speed on and off): {dur_mean:.3f} +- {dur_sd:.3f} s (min {dur_min:.3f}, max {dur_max:.3f})
  speed profile v ~ tau^a (1 - tau)^b: smooth fit a = {a}, b = {b} (SSE {sse:.2f}; unconstrained
  best {af}, {bf} with SSE {sse_free:.2f}; minimum jerk 2, 2: SSE {sse_mj:.2f}); peak speed at
  {tpk:.2f} +- {tpk_sd:.2f} of the movement time
  horizontal bow toward the hand's side: {kbow:.3f} +- {kbow_sd:.3f} of the horizontal chord,
  largest at {kbow_at:.2f} of the way (the "human-kinesis" SIL model's bow); the same deviation is
  {kbow3:.3f} +- {kbow3_sd:.3f} of the 3-D chord: the hand rises {k_rise:.2f} m to eye height over a
  {k_chh:.2f} m horizontal chord, which inflates a bow over the horizontal chord (not a table-top reach)
  start scatter: {st_lat:.3f} m lateral, {st_dep:.3f} m in depth (1 sd)
grab_dev/reach_trials.jsonl ({g_seq} sequences of {g_obj} objects, the last 0.40 m of the approach):
  arc above the chord: {lift:.3f} +- {lift_sd:.3f} of the chord
  horizontal bow of the approach: {gbow:.3f} +- {gbow_sd:.3f} of the chord; initial heading
  against the chord {hd:.1f} +- {hd_sd:.1f} deg (the approach arrives along its chord)
  lateral profile lat(s) / chord = w1 (27/4) s (1 - s)^2 + w2 (27/4) s^2 (1 - s) (s = progress
  along the chord; least squares per sequence, median R^2 {lw_r2:.2f}): w1 {lw1:.4f} +- {lw1_sd:.4f},
  w2 {lw2:.4f} +- {lw2_sd:.4f}, correlation {lw_corr:.2f} (the "human" SIL model draws (w1, w2) from these)
  wrist stop point from the object (start-to-object frame): right {er:.3f} +- {er_sd:.3f} m,
  along {ea:.3f} +- {ea_sd:.3f} m (negative = short of it), above {eu:.3f} +- {eu_sd:.3f} m; within one
  object's takes {er_w:.3f} / {ea_w:.3f} / {eu_w:.3f} m
"""

KINESIS_DURATION_S = ({dur_mean:.3f}, {dur_sd:.3f})  # mean, sd
KINESIS_DURATION_RANGE_S = ({dur_min:.3f}, {dur_max:.3f})
SPEED_PROFILE_AB = ({a}, {b})
KINESIS_BOW_FRAC = ({kbow:.3f}, {kbow_sd:.3f})  # mean, sd; positive = toward the hand's side
KINESIS_START_SD_M = ({st_lat:.3f}, {st_dep:.3f})  # lateral, depth
GRAB_LATERAL_W = ({lw1:.4f}, {lw2:.4f})  # mean (w1 early, w2 late), + = toward the hand's side
GRAB_LATERAL_COV = (({c11:.6f}, {c12:.6f}), ({c12:.6f}, {c22:.6f}))
GRAB_LIFT_FRAC = ({lift:.3f}, {lift_sd:.3f})  # mean, sd
GRAB_STOP_OFFSET_M = ({er:.3f}, {ea:.3f}, {eu:.3f})  # right, along, up (mean)
GRAB_STOP_WITHIN_OBJECT_SD_M = ({er_w:.3f}, {ea_w:.3f}, {eu_w:.3f})
'''


def render_module(k: dict[str, Any], g: dict[str, Any]) -> str:
    so = g["stop_offset_m"]
    lw = g["lateral_w"]
    return MODULE.format(
        k_trials=k["trials"], dur_mean=k["duration_s"]["mean"], dur_sd=k["duration_s"]["sd"],
        dur_min=k["duration_s"]["min"], dur_max=k["duration_s"]["max"], a=k["profile_ab"][0], b=k["profile_ab"][1],
        sse=k["profile_sse"], af=k["profile_ab_free"][0], bf=k["profile_ab_free"][1], sse_free=k["profile_sse_free"],
        sse_mj=k["minimum_jerk_sse"], tpk=k["peak_time_frac"]["mean"], tpk_sd=k["peak_time_frac"]["sd"],
        kbow=k["bow_frac"]["mean"], kbow_sd=k["bow_frac"]["sd"], kbow_at=k["bow_peak_progress"],
        kbow3=k["bow_frac_of_3d_chord"]["mean"], kbow3_sd=k["bow_frac_of_3d_chord"]["sd"],
        k_rise=k["chord_m"]["rise"], k_chh=k["chord_m"]["horizontal"],
        lw1=lw["mean"][0], lw2=lw["mean"][1], lw1_sd=math.sqrt(lw["cov"][0][0]), lw2_sd=math.sqrt(lw["cov"][1][1]),
        lw_corr=lw["cov"][0][1] / math.sqrt(lw["cov"][0][0] * lw["cov"][1][1]), lw_r2=lw["r2_median"],
        c11=lw["cov"][0][0], c12=lw["cov"][0][1], c22=lw["cov"][1][1],
        st_lat=k["start_sd_m"]["lateral"], st_dep=k["start_sd_m"]["depth"],
        g_seq=g["sequences"], g_obj=g["objects"], lift=g["lift_frac"]["mean"], lift_sd=g["lift_frac"]["sd"],
        gbow=g["bow_frac"]["mean"], gbow_sd=g["bow_frac"]["sd"], hd=g["initial_heading_deg"]["mean"],
        hd_sd=g["initial_heading_deg"]["sd"],
        er=so["right"]["mean"], er_sd=so["right"]["sd"], ea=so["along"]["mean"], ea_sd=so["along"]["sd"],
        eu=so["up"]["mean"], eu_sd=so["up"]["sd"], er_w=so["right"]["within_object_sd"],
        ea_w=so["along"]["within_object_sd"], eu_w=so["up"]["within_object_sd"],
    )


def real_data_files(data: Path, tool: str) -> tuple[Path, Path] | None:
    """(kinesis, grab_dev) files under ``data``; None after a one-line error naming the missing one."""
    kin, grab = data / "kinesis" / "rtgData.txt", data / "grab_dev" / "reach_trials.jsonl"
    for f in (kin, grab):
        if not f.is_file():
            print(f"{tool}: real data not found: {f}", file=sys.stderr)
            return None
    return kin, grab


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the shared data folder")
    p.add_argument("--write", type=Path, default=None, help="write the constants module here")
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    files = real_data_files(a.data, "reach_stats")
    if files is None:
        return 1
    kin, grab = files
    k, g = kinesis_stats(kin), grab_stats(grab)
    text = render_module(k, g)
    if a.write:
        a.write.write_text(text, encoding="utf-8")
    if a.json:
        print(json.dumps({"kinesis": k, "grab_dev": g}))
    else:
        print(text.split('"""')[1].strip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
