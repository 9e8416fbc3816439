"""Faults in whole sessions: the figures of docs/runtime.md ("Faults", "Safety").

Two scenarios, each ``prosthand run --sim`` in a child process (a crash is a non-zero exit
or a traceback, never hidden):

- ``grasp``: single layout, ``--trials 6`` with ``--bus-faults corrupt=0.05,drop=0.01``, on the
  simulated clock (``--fast``) and on the real clock, each beside the same seed without
  faults; per run: grasps, outcomes, crashes, out-of-range and stale commands, what the
  injector did and what the bridge caught;
- ``mute``: real clock only, ``--bus-faults mute-after-s=T`` with T spread over the reach and the
  grasp; per run: the time from the first unanswered request to the safe state
  (``safety.bus_loss_to_safe_ms``; also from the injector's first swallowed request,
  ``mute_to_safe_ms``), the exit status (4) and the stop reason.

Prints a table, ``--json`` one JSON object. Real-clock figures depend on the machine's load:
say which machine and how busy it was. Reproduce:
``.venv/bin/python tools/bench_faults.py`` (``--only grasp`` / ``--only mute``, ``--mute-runs N``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROSTHAND = [sys.executable, "-m", "rt"]


def run_session(args: list[str], out: Path, config_text: str = "", timeout_s: float = 900.0) -> dict:
    cfg = out.with_suffix(".toml")
    cfg.write_text(config_text)
    cmd = [*PROSTHAND, "run", "--sim", "--no-progress", "--no-plots", "--config", str(cfg), "--report", str(out), *args]
    t0 = time.monotonic()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)
    wall = time.monotonic() - t0
    rep_path = out / "report.json"
    report = json.loads(rep_path.read_text()) if rep_path.exists() else None
    crashed = "Traceback" in proc.stderr or report is None or proc.returncode not in (0, 3, 4)
    last = proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else ""
    return {"cmd": " ".join(["prosthand", *cmd[3:]]), "exit": proc.returncode, "crashed": crashed, "wall_s": round(wall, 1),
            "report": report, "stderr_last": last}


def grasp_row(label: str, res: dict) -> dict:
    r = res["report"] or {}
    s = r.get("summary", {})
    saf = r.get("safety", {})
    inj = (saf.get("faults_seen") or {}).get("injected") or {}
    bus = inj.get("bus") or {}
    seen = saf.get("faults_seen") or {}
    return {"label": label, "exit": res["exit"], "crashed": res["crashed"], "wall_s": res["wall_s"],
            "trials": s.get("trials"), "successes": s.get("successes"),
            "outcomes": [t["outcome"] for t in r.get("trials", [])],
            "commands_out_of_range": saf.get("commands_out_of_range"), "stale_commands": saf.get("stale_commands"),
            "corrupted_injected": bus.get("corrupted"), "dropped_injected": bus.get("dropped"),
            "corrupted_accepted": saf.get("corrupted_replies_accepted"),
            "checksum_errors": seen.get("bus_checksum_errors"), "timeouts": seen.get("bus_timeouts"),
            "failed_transactions": seen.get("bus_failed_transactions"), "bus_losses": saf.get("bus_losses"),
            "bus_losses_recovered": saf.get("bus_losses_recovered"),
            "deadline_misses": (r.get("latency") or {}).get("deadline_misses"), "cmd": res["cmd"]}


def scenario_grasp(tmp: Path, seed: int, trials: int, config_text: str) -> list[dict]:
    rows = []
    faults = ["--bus-faults", "corrupt=0.05,drop=0.01"]
    for clock, extra in (("simulated (--fast)", ["--fast"]), ("real", [])):
        for with_faults in (False, True):
            label = f"{clock}, {'corrupt=0.05,drop=0.01' if with_faults else 'no faults'}"
            out = tmp / f"grasp-{len(rows)}"
            res = run_session([*extra, "--trials", str(trials), "--layout", "single", "--seed", str(seed),
                               *(faults if with_faults else [])], out, config_text)
            rows.append(grasp_row(label, res))
            print(f"  {label}: {rows[-1]['successes']}/{rows[-1]['trials']} grasps, exit {res['exit']}", file=sys.stderr)
    return rows


def scenario_mute(tmp: Path, seed: int, runs: int, config_text: str) -> list[dict]:
    rows = []
    for k in range(runs):
        t = round(1.5 + 0.61 * k, 2)  # spread over the reach, the grasp and the release
        out = tmp / f"mute-{k}"
        res = run_session(["--trials", "2", "--layout", "single", "--seed", str(seed + k), "--bus-faults",
                           f"mute-after-s={t}"], out, config_text + "\n[hand]\nbus_recovery_s = 0.5\n")
        r = res["report"] or {}
        saf = r.get("safety", {})
        ev = out / "events.jsonl"
        lost = [e for e in (json.loads(x) for x in (ev.read_text().splitlines() if ev.exists() else []))
                if e["kind"] == "hand.bus_lost"]
        rows.append({"mute_after_s": t, "exit": res["exit"], "crashed": res["crashed"],
                     "bus_loss_to_safe_ms": saf.get("bus_loss_to_safe_ms"), "mute_to_safe_ms": saf.get("mute_to_safe_ms"),
                     "declared_by": lost[-1].get("by") if lost else None,
                     "outcomes": [x["outcome"] for x in r.get("trials", [])], "stopped_reason": r.get("stopped_reason"),
                     "stderr_last": res["stderr_last"], "cmd": res["cmd"]})
        print(f"  mute at {t} s: {rows[-1]['bus_loss_to_safe_ms']} ms, exit {res['exit']}", file=sys.stderr)
    return rows


def _pct(xs: list[float], q: float) -> float | None:
    if not xs:
        return None
    xs = sorted(xs)
    return round(xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))], 1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", choices=("grasp", "mute"), default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--mute-runs", type=int, default=10)
    ap.add_argument("--config", default=None, help="config TOML (its text is used for every run)")
    ap.add_argument("--keep", default=None, metavar="DIR", help="keep the report folders here")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    config_text = Path(args.config).read_text() if args.config else ""
    tmp = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="prosthand-faults-"))
    tmp.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()
    doc: dict = {"host_load_avg_at_start": [round(x, 2) for x in load0], "seed": args.seed}
    if args.only in (None, "grasp"):
        doc["grasp"] = scenario_grasp(tmp, args.seed, args.trials, config_text)
    if args.only in (None, "mute"):
        rows = scenario_mute(tmp, args.seed, args.mute_runs, config_text)
        vals = [r["bus_loss_to_safe_ms"] for r in rows if r["bus_loss_to_safe_ms"] is not None]
        doc["mute"] = {"runs": rows, "n": len(vals), "p50_ms": _pct(vals, 0.5), "max_ms": max(vals) if vals else None,
                       "within_100_ms": sum(v <= 100.0 for v in vals), "exit_4": sum(r["exit"] == 4 for r in rows),
                       "crashes": sum(r["crashed"] for r in rows)}
    doc["host_load_avg_at_end"] = [round(x, 2) for x in os.getloadavg()]
    if args.json:
        print(json.dumps(doc))
        return 0
    if "grasp" in doc:
        print("grasp (single layout, SIL): label | grasps | exit | crashed | out-of-range | stale | corrupted injected / "
              "accepted | dropped | checksum errors | timeouts | failed transactions | bus losses (recovered)")
        for r in doc["grasp"]:
            print(f"  {r['label']:<42} {r['successes']}/{r['trials']}  exit {r['exit']}  crashed {r['crashed']}  "
                  f"{r['commands_out_of_range']}  {r['stale_commands']}  {r['corrupted_injected']}/{r['corrupted_accepted']}  "
                  f"{r['dropped_injected']}  {r['checksum_errors']}  {r['timeouts']}  {r['failed_transactions']}  "
                  f"{r['bus_losses']} ({r['bus_losses_recovered']})  {r['outcomes']}")
    if "mute" in doc:
        m = doc["mute"]
        print(f"mute (real clock): {m['n']} runs, first unanswered request -> safe state p50 {m['p50_ms']} ms, "
              f"max {m['max_ms']} ms, {m['within_100_ms']}/{m['n']} within 100 ms; exit 4: {m['exit_4']}/{len(m['runs'])}; "
              f"crashes {m['crashes']}")
        for r in m["runs"]:
            print(f"  mute-after-s={r['mute_after_s']:<5} {r['bus_loss_to_safe_ms']} ms (from the injector's first "
                  f"swallowed request {r['mute_to_safe_ms']} ms, by {r['declared_by']})  exit {r['exit']}  {r['outcomes']}")
    print(f"load average at start {doc['host_load_avg_at_start']}, at end {doc['host_load_avg_at_end']}; report folders: {tmp}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
