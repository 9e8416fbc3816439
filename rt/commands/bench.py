"""``prosthand bench paper``: the paper's experiment in the SIL (intent accuracy against object
spacing; SG-GM against Static-MC), as a table anyone can regenerate without hardware."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rt.errors import ProsthandError

BENCH_DOC = """\
Runs the paper's protocol in the SIL, closed loop (rendered frames -> marker tracking ->
intent -> library -> controller -> emulated hand on a pty), trials spread over --jobs
worker processes, and writes into DIR (docs/bench.md has the protocol and every key):

  bench.json   {format, version, default_method,
                intent: {method: {"0.30"|"0.25"|"0.20"|"0.15"|"mean": {trials, accuracy, decision_doc_mean,
                         decided}}} for mtr-gie, head-vmc, hand-vmc and the default,
                grasp: {sggm|static-mc: {single|multi: {trials, success_rate, r2_median, r2_mean,
                        r2_eq10_median, r2_eq10_mean (R² as the paper's eq. 10 writes it), rmse_deg_mean,
                        duration_s_mean, duration_s_std, after_reach_s_mean,
                        after_reach_s_median}}} (sggm multi also success_rate_by_spacing),
                paper: the paper's figures in the same shape, trials_per_condition, jobs, seed, config,
                clock, wall_s, sim_s, realtime_factor (simulated s per wall s, all jobs),
                realtime_factor_per_job, host, notes, figures}
  bench.md     the tables, ours beside the paper's, each number with its trial count
  trials.json  every trial as report.json has it, with its condition and unit
  *.png        intent_accuracy.png, grasp.png, angles_per_object.png

The same seed gives the same bench.json (wall times aside), whatever --jobs is. Every figure
is SIMULATED (SIL); the paper's are real. --bus-faults / --camera-faults / --detector-faults
inject faults into every worker session (bench.json "faults": the plan and the summed
safety figures). Exit status 0, or 1 with a one-line reason."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmarks of the method (the paper's experiment in the SIL)",
                       description="Benchmarks. `bench paper`: the paper's experiment as a benchmark.")
    bsub = p.add_subparsers(dest="bench_command", metavar="SUITE")
    q = bsub.add_parser("paper", help="the paper's intent and grasp table, regenerated in the SIL",
                        description=BENCH_DOC, formatter_class=argparse.RawDescriptionHelpFormatter)
    q.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    q.add_argument("--trials", type=int, default=10, help="trials per condition (per spacing; per controller "
                   "and layout) (default 10)")
    q.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    q.add_argument("--seed", type=int, default=0, help="benchmark seed (default 0)")
    q.add_argument("--config", default=None, help="TOML config (default: built-in defaults)")
    q.add_argument("--no-progress", action="store_true", help="no progress bar")
    q.add_argument("--json", action="store_true", help="print bench.json to stdout")
    from rt.commands.run import add_fault_flags

    add_fault_flags(q)  # every worker session gets them (--fast: stall-ms is refused)
    q.set_defaults(func=run_paper)
    p.set_defaults(func=lambda args: _usage(p))


def _usage(p: argparse.ArgumentParser) -> int:
    p.print_help()
    return 2


def run_paper(args: argparse.Namespace) -> int:
    from rt.bench.paper import SPACINGS, run_bench
    from rt.commands.run import fault_plan
    from rt.runtime.jsonout import json_safe

    if args.out.exists() and not args.out.is_dir():
        raise ProsthandError(f"--out {args.out}: exists and is not a folder")
    doc = run_bench(args.out, trials=args.trials, jobs=args.jobs, seed=args.seed, config=args.config,
                    progress=not args.no_progress, faults=fault_plan(args, fast=True))
    if args.json:
        print(json.dumps(json_safe(doc)))
        return 0
    d = doc["default_method"]
    acc = " ".join(f"{s}:{_pct(doc['intent'][d][s]['accuracy'])}" for s in SPACINGS)
    g = doc["grasp"]["sggm"]
    print(f"intent ({d}, SIMULATED closed loop): {acc}")
    for layout in ("single", "multi"):
        s = g[layout]
        print(f"SG-GM {layout}: success {_pct(s['success_rate'])}, R2 median {s['r2_median']}, "
              f"RMSE {s['rmse_deg_mean']} deg, duration {s['duration_s_mean']} s (n={s['trials']})")
    print(f"wall {doc['wall_s']} s, simulated {doc['sim_s']} s, realtime factor {doc['realtime_factor']}")
    print(f"wrote {args.out.resolve()}: bench.json, bench.md, " + ", ".join(doc["figures"]), file=sys.stderr)
    return 0


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f}%"
