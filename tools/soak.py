"""Faulty soak: N minutes of real-time SIL at 30 Hz with faults on, minute by minute.

Runs ``prosthand run --sim`` (real clock, trials until stopped) in a child process with
``--bus-faults corrupt=0.01,drop=0.005`` and a 2 s camera blackout every 5 minutes, the first
at 2.5 min (``--camera-faults blackout-after-s=150,blackout-s=2,blackout-every-s=300``), samples the
child's memory (VmRSS, RssAnon, RssFile from /proc) every 2 s, stops it with SIGTERM after N
minutes (the session ends its trial, opens the hand and writes its report), then reads the
report folder (report.json, events.jsonl). Prints a table per minute and a summary (``--json``:
one JSON object):

- per minute: VmRSS (first sample and floor), RssAnon floor, trials started, grasps, deadline-miss
  runs (``degrade.skip_optional``), hand losses and their recoveries (``hand.bus_lost`` /
  ``hand.bus_back``), bus faults and recoveries (``hand.bus_fault`` / ``hand.bus_recovered``),
  camera errors (``camera.error``: the blackout's timed-out reads), injected blackouts;
- summary: deadline misses, recoveries (every loss, bus fault and blackout the session came
  back from), crashes (a non-zero exit, a traceback or a dead thread on stderr, no report),
  safety (out-of-range and stale commands: must be 0), RSS floor slopes (MB/h).

Reproduce: ``nice -n 10 .venv/bin/python tools/soak.py --minutes 10`` (the 60-minute soak of the
reliability issue: ``--minutes 60``; run it on a machine nothing else loads). Figures are
real-clock measurements on the machine it runs on: say which, and how busy it was.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tools.bench_runtime import _floors, _slope_per_hour, rss_mb  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PROSTHAND = [sys.executable, "-m", "rt"]

COUNTED = {
    "trials": "trial.reach",
    "miss_runs": "degrade.skip_optional",
    "bus_lost": "hand.bus_lost",
    "bus_back": "hand.bus_back",
    "bus_faults": "hand.bus_fault",
    "bus_recovered": "hand.bus_recovered",
    "camera_errors": "camera.error",
    "hand_recovered": "hand.recovered",
}


def run_soak(minutes: float, rate: int, seed: int, corrupt: float, drop: float, blackout_every_s: float,
             blackout_s: float, out: Path, config: str | None, blackout_after_s: float | None = None) -> dict:
    bus = f"corrupt={corrupt:g},drop={drop:g}"
    after = blackout_every_s / 2 if blackout_after_s is None else blackout_after_s
    cam = f"blackout-after-s={after:g},blackout-s={blackout_s:g},blackout-every-s={blackout_every_s:g}"
    cmd = [*PROSTHAND, "run", "--sim", "--trials", "1000000", "--rate", str(rate), "--seed", str(seed), "--no-progress",
           "--no-plots", "--report", str(out), "--bus-faults", bus, "--camera-faults", cam]
    if config:
        cmd += ["--config", config]
    t_start = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    samples: list[tuple[float, float, float, float]] = []
    stop = threading.Event()

    def sample() -> None:
        while not stop.is_set():
            v = rss_mb(proc.pid)
            if v is not None:
                samples.append((time.monotonic() - t_start, *v))
            stop.wait(2.0)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    outs: dict[str, str] = {}

    def drain(name: str, stream) -> None:  # noqa: ANN001 - a text pipe
        outs[name] = stream.read()

    readers = [threading.Thread(target=drain, args=(n, s), daemon=True) for n, s in (("out", proc.stdout),
                                                                                      ("err", proc.stderr))]
    for r in readers:
        r.start()
    deadline = t_start + minutes * 60.0
    while proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.5)
    died_early = proc.poll() is not None
    if not died_early:
        proc.send_signal(signal.SIGTERM)
    try:
        code = proc.wait(120)
    except subprocess.TimeoutExpired:
        proc.kill()
        code = proc.wait()
    stop.set()
    th.join()
    for r in readers:
        r.join(10)
    wall = time.monotonic() - t_start
    err = outs.get("err", "")
    rep_path = out / "report.json"
    report = json.loads(rep_path.read_text()) if rep_path.exists() else None
    events = []
    ev_path = out / "events.jsonl"
    if ev_path.exists():
        for line in ev_path.read_text().splitlines():
            try:
                events.append(json.loads(line))
            except json.JSONDecodeError:
                pass
    crashes = []
    if code != 0:
        crashes.append(f"exit status {code}")
    if died_early:
        crashes.append("the session ended before it was stopped")
    if "Traceback" in err:
        crashes.append("a traceback on stderr")
    if "Exception in thread" in err:
        crashes.append("a thread died")
    if report is None:
        crashes.append("no report.json")
    n_min = max(1, int(-(-wall // 60)))
    per = [{"minute": m + 1, **{k: 0 for k in COUNTED}, "grasps": 0, "blackouts": 0} for m in range(n_min)]
    for e in events:
        m = int((float(e["t_s"]) - t_start) // 60)
        if not 0 <= m < n_min:
            continue
        for key, kind in COUNTED.items():
            if e["kind"] == kind:
                per[m][key] += 1
        if e["kind"] == "trial.grasped" and e.get("success"):
            per[m]["grasps"] += 1
    inj = ((report or {}).get("safety", {}).get("faults_seen") or {}).get("injected") or {}
    starts = ((inj.get("camera") or {}).get("blackout_starts_s")) or []
    armed_at = None  # blackout starts count from the loop's start: find it from the first trial event
    first = next((e for e in events if e["kind"].startswith("trial.")), None)
    if first is not None:
        armed_at = float(first["t_s"]) - t_start
    for s in starts:
        m = int(((armed_at or 0.0) + float(s)) // 60)
        if 0 <= m < n_min:
            per[m]["blackouts"] += 1
    for m, row in enumerate(per):
        win = [x for x in samples if max(20.0, 60.0 * m) <= x[0] < 60.0 * (m + 1)]  # from 20 s: start-up done
        row["rss_mb_first"] = round(win[0][1], 1) if win else None
        row["rss_mb_floor"] = round(min(x[1] for x in win), 1) if win else None
        row["rss_anon_mb_floor"] = round(min(x[2] for x in win), 1) if win else None
    rss = [(t, v) for t, v, _, _ in samples]
    anon = [(t, a) for t, _, a, _ in samples]
    saf = (report or {}).get("safety", {})
    lat = (report or {}).get("latency", {})
    summ = (report or {}).get("summary", {})
    blackouts_survived = sum(1 for s in starts if any(
        e["kind"] == "trial.grasped" and float(e["t_s"]) - t_start > (armed_at or 0.0) + float(s) + blackout_s
        for e in events))
    recoveries = {"bus_losses_recovered": sum(r["bus_back"] for r in per),
                  "bus_faults_recovered": sum(r["bus_recovered"] for r in per),
                  "hand_recovered_between_trials": sum(r["hand_recovered"] for r in per),
                  "camera_blackouts_survived": blackouts_survived}
    return {
        "command": " ".join(["prosthand", *cmd[3:]]),
        "minutes": minutes, "rate_hz": rate, "wall_s": round(wall, 1), "exit": code, "crashes": crashes,
        "host": (report or {}).get("host"),
        "load_avg_end": [round(x, 2) for x in os.getloadavg()],
        "frames": lat.get("frames"), "deadline_misses": lat.get("deadline_misses"),
        "misses_by_stage": lat.get("misses_by_stage"), "frame_to_command_ms": lat.get("frame_to_command_ms"),
        "trials": summ.get("trials"), "successes": summ.get("successes"),
        "recoveries": recoveries,
        "bus_losses": saf.get("bus_losses"), "bus_loss_recovered_max_ms": saf.get("bus_loss_recovered_max_ms"),
        "camera_losses": saf.get("camera_losses"), "camera_loss_to_hold_ms": saf.get("camera_loss_to_hold_ms"),
        "commands_out_of_range": saf.get("commands_out_of_range"), "stale_commands": saf.get("stale_commands"),
        "corrupted_replies_accepted": saf.get("corrupted_replies_accepted"),
        "faults_seen": {k: v for k, v in (saf.get("faults_seen") or {}).items() if k != "injected"},
        "injected": inj,
        "rss_mb_floor_by_minute": [round(v, 1) for _, v in _floors(rss, wall / 60.0)],
        "rss_anon_mb_floor_by_minute": [round(v, 1) for _, v in _floors(anon, wall / 60.0)],
        "rss_mb_floor_slope_per_hour": _slope_per_hour(_floors(rss, wall / 60.0)),
        "rss_anon_mb_floor_slope_per_hour": _slope_per_hour(_floors(anon, wall / 60.0)),
        "rss_mb_max": round(max(v for _, v in rss), 1) if rss else None,
        "per_minute": per,
        "report_dir": str(out),
        "stderr_tail": err.strip().splitlines()[-3:],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=int, default=30, choices=(30, 60, 90))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--corrupt", type=float, default=0.01)
    ap.add_argument("--drop", type=float, default=0.005)
    ap.add_argument("--blackout-every-s", type=float, default=300.0)
    ap.add_argument("--blackout-s", type=float, default=2.0)
    ap.add_argument("--blackout-after-s", type=float, default=None,
                    help="first blackout (s after the loop started; default: half of --blackout-every-s)")
    ap.add_argument("--config", default=None)
    ap.add_argument("--out", default=None, metavar="DIR", help="report folder of the session (default: a temp folder)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="prosthand-soak-")) / "report"
    doc = run_soak(args.minutes, args.rate, args.seed, args.corrupt, args.drop, args.blackout_every_s, args.blackout_s,
                   out, args.config, args.blackout_after_s)
    if args.json:
        print(json.dumps(doc))
        return 0 if not doc["crashes"] else 1
    host = doc["host"] or {}
    print(f"faulty soak: {doc['command']}")
    print(f"host {host.get('cpu_model')}, {host.get('cores')} cores; {doc['wall_s']} s wall; load average at the end "
          f"{doc['load_avg_end']}")
    cols = ["minute", "rss_mb_first", "rss_mb_floor", "rss_anon_mb_floor", "trials", "grasps", "miss_runs", "bus_lost",
            "bus_back", "bus_faults", "bus_recovered", "camera_errors", "blackouts"]
    print(" ".join(f"{c:>14}" for c in cols))
    for row in doc["per_minute"]:
        print(" ".join(f"{str(row[c]):>14}" for c in cols))
    f2c = doc["frame_to_command_ms"] or {}
    print(f"frames {doc['frames']}, deadline misses {doc['deadline_misses']} ({doc['misses_by_stage']}), "
          f"frame-to-command p50 {f2c.get('p50_ms')} p99 {f2c.get('p99_ms')} ms")
    print(f"trials {doc['trials']}, grasps {doc['successes']}; recoveries {doc['recoveries']}")
    print(f"crashes: {doc['crashes'] or 'none'}; commands out of range {doc['commands_out_of_range']}, stale "
          f"{doc['stale_commands']}, corrupted replies accepted {doc['corrupted_replies_accepted']}")
    print(f"injected: bus {doc['injected'].get('bus')}; camera blackouts at {((doc['injected'].get('camera') or {}).get('blackout_starts_s'))} s")
    print(f"RSS floor by minute {doc['rss_mb_floor_by_minute']} MB (slope {doc['rss_mb_floor_slope_per_hour']} MB/h); "
          f"RssAnon floor {doc['rss_anon_mb_floor_by_minute']} MB (slope {doc['rss_anon_mb_floor_slope_per_hour']} MB/h); "
          f"max {doc['rss_mb_max']} MB")
    print(f"report folder: {doc['report_dir']}")
    return 0 if not doc["crashes"] else 1


if __name__ == "__main__":
    sys.exit(main())
