"""Peak grip force on the realistic RH56 in the SIL: the grip table of docs/tuning.md.

For each grip configuration (the default squeeze grip, and the paper's per-DOF rule with one
target for every class), ``prosthand run --sim --fast --trials N --layout single --seed S``
for each seed, each in a child process; from each report.json: the grasps held of those that
reached grasp_done, and ``peak_force_n`` against ``grip_target_n`` per trial. The figure of
issue 13 is the share of grasps with the default target (control.force_threshold_n) that
peak at <= --limit-n newtons. SIMULATED (lockstep, simulated clock).

Prints a table, ``--json`` one JSON object. Reproduce:
``.venv/bin/python tools/bench_grip.py`` (``--seeds 1 2 3 --trials 6``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = {
    "squeeze (defaults)": "",
    "per_dof (the paper's), one target": '[control]\ngrip_mode = "per_dof"\ngrip_force_by_class = {}\n',
}


def run(seed: int, trials: int, config_text: str, tmp: Path) -> list[dict]:
    tag = f"s{seed}-{abs(hash(config_text)) % 10_000}"
    cfg = tmp / f"{tag}.toml"
    cfg.write_text(config_text)
    out = tmp / tag
    cmd = [sys.executable, "-m", "rt", "run", "--sim", "--fast", "--no-progress", "--no-plots", "--trials", str(trials),
           "--layout", "single", "--seed", str(seed), "--config", str(cfg), "--report", str(out)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=1800)
    if proc.returncode != 0:
        raise SystemExit(f"bench_grip: {' '.join(cmd)} exited {proc.returncode}: {proc.stderr.strip()[-300:]}")
    return json.loads((out / "report.json").read_text())["trials"]


def summarise(trials: list[dict], default_n: float, limit_n: float) -> dict:
    done = [t for t in trials if t["outcome"] == "grasp_done"]
    with_peak = [t for t in done if t.get("peak_force_n") is not None]
    default = [t["peak_force_n"] for t in with_peak if t.get("grip_target_n") is not None
               and t["grip_target_n"] <= default_n * 1.5]
    return {
        "trials": len(trials),
        "grasp_done": len(done),
        "held": sum(1 for t in done if t["success"]),
        "default_target_grasps": len(default),
        "default_target_within_limit": sum(1 for p in default if p <= limit_n),
        "default_target_peak_median_n": round(statistics.median(default), 3) if default else None,
        "default_target_peak_max_n": max(default) if default else None,
        "other_targets": sorted({(t["object"], t["grip_target_n"], t["peak_force_n"]) for t in with_peak
                                 if t.get("grip_target_n") is not None and t["grip_target_n"] > default_n * 1.5}),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--limit-n", type=float, default=6.0, help="the peak limit of the default target (N)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from rt.config import load_config

    default_n = float(load_config(None).control.force_threshold_n)
    out: dict = {"clock": "SIMULATED", "seeds": args.seeds, "trials_per_seed": args.trials, "limit_n": args.limit_n,
                 "default_target_n": default_n, "configs": {}}
    with tempfile.TemporaryDirectory(prefix="prosthand-grip-") as tmp:
        for name, text in CONFIGS.items():
            trials: list[dict] = []
            for seed in args.seeds:
                print(f"  {name}, seed {seed} ...", file=sys.stderr, flush=True)
                trials += run(seed, args.trials, text, Path(tmp))
            out["configs"][name] = summarise(trials, default_n, args.limit_n)
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"SIMULATED: seeds {args.seeds} x {args.trials} trials, single layout, realistic RH56; "
          f"default target {default_n:g} N, limit {args.limit_n:g} N")
    print("| grip | held / grasp_done | default-target grasps <= limit | peak median, max (N) | other targets (object, target, peak) |")
    print("|---|---|---|---|---|")
    for name, s in out["configs"].items():
        print(f"| {name} | {s['held']}/{s['grasp_done']} | {s['default_target_within_limit']}/{s['default_target_grasps']} | "
              f"{s['default_target_peak_median_n']}, {s['default_target_peak_max_n']} | {s['other_targets']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
