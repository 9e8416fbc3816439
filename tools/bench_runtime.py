"""Runtime soak benchmark: N minutes (default 10) of real-time SIL at 30 Hz, plus start-up.

Prints one table (and ``--json``: the same numbers as one JSON object):

- cold start: ``prosthand run --sim --trials 1 --exit-after-first-detection`` with an EMPTY
  numba cache (``NUMBA_CACHE_DIR`` = a new temp folder): process start -> first command
  written to the (emulated) hand's bus, target <= 10 s; and process start -> the detector's
  first result (a cold start runs the loop while the detector path still compiles);
- warm start: the same command again with that (now filled) cache; target <= 3 s;
- soak: ``prosthand profile --sim --frames MINUTES*60*RATE --json`` in a child process:
  deadline misses (target 0), frame-to-command p50/p99 (target p99 <= 20 ms), detector
  rate, per-stage p99; memory (VmRSS of the child) 20 s after its start and at the end, by
  minute, each minute's floor (lowest sample) and the floors' least-squares slope in MB/h,
  for VmRSS and its two parts: RssAnon (heap and buffers: what a leak grows) and RssFile
  (pages of mapped files, e.g. a library's code the first time it runs).

Reproduce: ``.venv/bin/python tools/bench_runtime.py --minutes 10`` (``--minutes 1`` for a
quick look; ``--fifo`` runs the soak with ``loop.sched_fifo = true`` where permitted).
Start-up of the real perception path too: ``--recording DIR`` (a folder recording, e.g.
``prosthand sim record --out DIR --seconds 5 --rate 90``; ``profile --recording DIR
--exit-after-first-detection``, real ONNX detector), ``--repeats N`` cold/warm pairs,
``--skip-soak`` for the start-up alone.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROSTHAND = [sys.executable, "-m", "rt"]


def _last_json(text: str) -> dict:
    for line in reversed(text.strip().splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    raise RuntimeError(f"no JSON in the output:\n{text[-2000:]}")


def start_time(cache_dir: str, env_extra: dict[str, str] | None = None, recording: str | None = None,
               rate: int = 90) -> dict:
    """One start-up: the SIL session (``run --sim``), or with ``recording`` the real perception
    path (``profile --recording``: the ONNX detector, the emulated hand in its own process)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir, **(env_extra or {})}
    t = time.monotonic()
    if recording is None:
        cmd = [*PROSTHAND, "run", "--sim", "--trials", "1", "--exit-after-first-detection", "--no-progress", "--json",
               "--no-plots"]
    else:
        cmd = [*PROSTHAND, "profile", "--recording", recording, "--rate", str(rate), "--frames", "100000",
               "--exit-after-first-detection", "--json"]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    wall = time.monotonic() - t
    if proc.returncode != 0:
        raise RuntimeError(f"start-up run failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    rep = _last_json(proc.stdout)
    st = rep["startup"]
    return {"first_command_s": st["process_to_first_command_s"], "first_detection_s": st["process_to_first_detection_s"],
            "detector_deferred": st["detector_deferred"], "children": st["warm_up_children"],
            "warm_up_s": st["warm_up_s"], "process_wall_s": round(wall, 3)}


def rss_mb(pid: int) -> tuple[float, float, float] | None:
    """(VmRSS, RssAnon, RssFile) of ``pid`` in MB: RssAnon is the heap and the buffers (what a
    leak grows); RssFile is pages of mapped files (the libraries' code, as it is first run)."""
    try:
        fields = {}
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            key, _, rest = line.partition(":")
            if key in ("VmRSS", "RssAnon", "RssFile"):
                fields[key] = int(rest.split()[0]) / 1024.0
        return fields["VmRSS"], fields.get("RssAnon", float("nan")), fields.get("RssFile", float("nan"))
    except (OSError, KeyError, ValueError, IndexError):
        return None


def _floors(samples: list[tuple[float, float]], minutes: float) -> list[tuple[int, float]]:
    """Each whole minute's lowest sample (from 20 s on): after a trial's collection and
    malloc_trim, without the trial's transient buffers, i.e. what stays."""
    out = []
    for m in range(1, int(minutes) + 1):
        win = [v for t, v in samples if max(20.0, 60.0 * (m - 1)) <= t < 60.0 * m]
        if win:
            out.append((m, min(win)))
    return out


def _slope_per_hour(floors: list[tuple[int, float]]) -> float | None:
    if len(floors) < 3:
        return None
    ms = [m for m, _ in floors]
    vs = [v for _, v in floors]
    mm, mv = sum(ms) / len(ms), sum(vs) / len(vs)
    return round(60.0 * sum((a - mm) * (b - mv) for a, b in zip(ms, vs, strict=True)) / sum((a - mm) ** 2 for a in ms), 2)


def soak(minutes: float, rate: int, seed: int, config: str | None) -> dict:
    frames = int(minutes * 60 * rate)
    cmd = [*PROSTHAND, "profile", "--sim", "--frames", str(frames), "--rate", str(rate), "--seed", str(seed), "--json"]
    if config:
        cmd += ["--config", config]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    samples: list[tuple[float, float]] = []
    anon: list[tuple[float, float]] = []
    files: list[tuple[float, float]] = []
    stop = threading.Event()

    def sample() -> None:
        t0 = time.monotonic()
        while not stop.is_set():
            v = rss_mb(proc.pid)
            if v is not None:
                t = time.monotonic() - t0
                samples.append((t, v[0]))
                anon.append((t, v[1]))
                files.append((t, v[2]))
            stop.wait(2.0)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    out, err = proc.communicate(timeout=minutes * 60 * 3 + 600)
    stop.set()
    th.join()
    if proc.returncode != 0:
        raise RuntimeError(f"soak failed ({proc.returncode}):\n{err[-3000:]}")
    doc = _last_json(out)
    after = [v for t, v in samples if t >= 20.0] or [v for _, v in samples]
    doc["rss_mb_start"] = round(after[0], 1) if after else None
    doc["rss_mb_end"] = round(after[-1], 1) if after else None
    doc["rss_mb_max"] = round(max(v for _, v in samples), 1) if samples else None
    # the curve: the first sample at or after each whole minute (growth that levels off is
    # warm-up; growth that keeps its slope is a leak)
    by_minute = []
    for m in range(1, int(minutes) + 1):
        later = [v for t, v in samples if t >= 60.0 * m]
        if later:
            by_minute.append(round(later[0], 1))
    doc["rss_mb_by_minute"] = by_minute
    # each minute's floor, and the floors' least-squares slope: growth that keeps its slope is
    # a leak; RssFile grows once when a library's code first runs (bounded by its size)
    for key, series in (("rss", samples), ("rss_anon", anon), ("rss_file", files)):
        floors = _floors(series, minutes)
        doc[f"{key}_mb_floor_by_minute"] = [round(v, 1) for _, v in floors]
        doc[f"{key}_mb_floor_slope_per_hour"] = _slope_per_hour(floors)
    return doc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=int, default=30, choices=(30, 60, 90))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--config", default=None, help="config TOML for the soak")
    ap.add_argument("--fifo", action="store_true", help="soak with loop.sched_fifo = true")
    ap.add_argument("--skip-startup", action="store_true")
    ap.add_argument("--skip-soak", action="store_true", help="start-up only")
    ap.add_argument("--recording", default=None, metavar="DIR",
                    help="also time the start-up of the real perception path on this recording (profile --recording, "
                    "e.g. one made by `prosthand sim record --rate 90`)")
    ap.add_argument("--repeats", type=int, default=1, help="cold/warm start-up pairs (default 1)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    result: dict = {"minutes": args.minutes, "rate_hz": args.rate}
    if not args.skip_startup:
        for key, rec in (("", None), ("recording_", args.recording)):
            if key and rec is None:
                continue
            pairs = []
            for _ in range(max(1, args.repeats)):
                with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
                    pairs.append((start_time(cache, recording=rec, rate=args.rate if rec else 90),
                                  start_time(cache, recording=rec, rate=args.rate if rec else 90)))
            result[f"{key}cold_start"], result[f"{key}warm_start"] = pairs[-1]
            result[f"{key}startup_repeats"] = [{"cold": c, "warm": w} for c, w in pairs]
            result[f"{key}load_avg"] = [round(x, 2) for x in os.getloadavg()]
    if args.skip_soak:
        if args.json:
            print(json.dumps(result))
            return 0
        for key in ("", "recording_"):
            for c_w in result.get(f"{key}startup_repeats", []):
                c, w = c_w["cold"], c_w["warm"]
                print(f"{'recording' if key else 'SIL'} start-up: cold first command {c['first_command_s']} s, first "
                      f"detection {c['first_detection_s']} s; warm {w['first_command_s']} / {w['first_detection_s']} s "
                      f"(load {result[f'{key}load_avg']})")
        return 0
    config = args.config
    tmp_cfg = None
    if args.fifo:
        text = Path(config).read_text() if config else ""
        if "[loop]" in text:
            raise SystemExit("--fifo with a config that has a [loop] section: set loop.sched_fifo there instead")
        tmp_cfg = tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False)
        tmp_cfg.write(text + "\n[loop]\nsched_fifo = true\n")
        tmp_cfg.close()
        config = tmp_cfg.name
    try:
        s = soak(args.minutes, args.rate, args.seed, config)
    finally:
        if tmp_cfg is not None:
            os.unlink(tmp_cfg.name)
    result["soak"] = s
    if args.json:
        print(json.dumps(result))
        return 0
    host = s["host"]
    f2c = s["frame_to_command_ms"]
    det = s["detector"]
    rows = [
        ("host", f"{host['cpu_model']}, {host['cores']} cores", ""),
        ("soak", f"{s['frames']} frames at {s['rate_hz']} Hz ({args.minutes:g} min real time, SIL)", ""),
        ("deadline misses", f"{s['deadline_misses']} (blamed: {s.get('misses_by_stage', {})})", "0"),
        ("skipped slots", str(s["skipped_slots"]), ""),
        ("frame-to-command p50", f"{f2c['p50_ms']:.2f} ms", ""),
        ("frame-to-command p99", f"{f2c['p99_ms']:.2f} ms", "<= 20 ms"),
        ("frame-to-command max", f"{f2c['max_ms']:.2f} ms", ""),
        ("frame time p99", f"{s['frame_ms']['p99_ms']:.2f} ms", f"< {s['budget_ms']:.1f} ms"),
        ("detector rate", f"{det['rate_hz_achieved']} Hz (config {det['rate_hz_config']:g} Hz)", ""),
        ("RSS start / end / max", f"{s['rss_mb_start']} / {s['rss_mb_end']} / {s['rss_mb_max']} MB", "no growth"),
        ("RSS by minute", " ".join(str(v) for v in s["rss_mb_by_minute"]) + " MB", ""),
        ("RSS floor by minute", " ".join(str(v) for v in s["rss_mb_floor_by_minute"]) + " MB", ""),
        ("  RssAnon floor", " ".join(str(v) for v in s["rss_anon_mb_floor_by_minute"]) + " MB", "flat"),
        ("  RssFile floor", " ".join(str(v) for v in s["rss_file_mb_floor_by_minute"]) + " MB", ""),
        ("floor slope RSS / anon / file", f"{s['rss_mb_floor_slope_per_hour']} / {s['rss_anon_mb_floor_slope_per_hour']} / "
                                          f"{s['rss_file_mb_floor_slope_per_hour']} MB/h", "anon ~0"),
        ("jitter", "; ".join(f"{k}: {v}" for k, v in s["jitter"].items() if k != "idle_gc"), ""),
    ]
    if "cold_start" in result:
        c, w_ = result["cold_start"], result["warm_start"]
        rows.insert(1, ("cold start (empty numba cache)", f"{c['first_command_s']} s to the first command", "<= 10 s"))
        rows.insert(2, ("  detector running", f"{c['first_detection_s']} s to its first result"
                        + (" (deferred while the detector path compiled)" if c["detector_deferred"] else ""), ""))
        rows.insert(3, ("warm start", f"{w_['first_command_s']} s to the first command", "<= 3 s"))
        rows.insert(4, ("  detector running", f"{w_['first_detection_s']} s to its first result", ""))
    w = max(len(r[0]) for r in rows)
    for name, value, target in rows:
        print(f"{name:<{w}}  {value:<60}  {('target ' + target) if target else ''}")
    print("per-stage p99 (ms): " + ", ".join(f"{k} {v['p99_ms']}" for k, v in s["per_stage"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
