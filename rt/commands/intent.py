"""``prosthand intent eval``: run an intent estimator over recorded or synthetic reach trials."""

from __future__ import annotations

import argparse
import json

from rt.config import load_config
from rt.errors import ConfigError
from rt.intent import METHODS, make_estimator
from rt.intent.trials import evaluate, load_trials

EVAL_DOC = """\
Run METHOD (default: [intent] method = reach-goal) over every trial of FILE (JSONL, one
trial per line, format in docs/intent.md:
{"objects": [{"id", "class", "xyz": [x, y, z]}, ...], "intended": id, "spacing_m": s,
"wrist": [[t, x, y, z], ...]}; head-camera frame, metres, seconds, right hand unless
[intent] hand_side says otherwise). The decision is the estimator's first commit.

--json prints one object:
  method               the method name
  trials               number of trials
  accuracy             correct decisions / trials (no decision counts as wrong; paper eq. 14)
  decided              trials with a decision / trials
  mean_decision_doc    mean DoC at the decision over decided trials (null if none)
  mean_decision_time_s mean decision time over decided trials (null if none)
  per_trial            [{"decided": id or null, "correct": bool,
                         "decision_time_s": time of the commit from the trial's first sample (s) or null,
                         "decision_doc": DoC at the commit (paper eq. 16 on the wrist's distance to the
                                         intended object: 0 at the first sample, 1 at the last) or null}]
  by_spacing           {"0.3": {"trials", "accuracy", "decided", "mean_decision_doc",
                                "mean_decision_time_s"}, ...} (trials without spacing_m under "none")
Without --json a short table is printed. Estimator settings come from [intent] of --config.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("intent", help="grasping-intent estimation tools (reach-goal, MTR-GIE and baselines)")
    isub = p.add_subparsers(dest="intent_command", metavar="ACTION", required=True)
    ev = isub.add_parser(
        "eval",
        help="accuracy and decision DoC of an estimator over reach trials",
        description=EVAL_DOC,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ev.add_argument("--trials", required=True, metavar="FILE.jsonl", help="reach trials, one JSON object per line")
    ev.add_argument("--method", default=None, choices=METHODS,
                    help="estimator (default: [intent] method, reach-goal unless the config says otherwise; "
                         "mtr-gie is the paper's method)")
    ev.add_argument("--config", default=None, help="TOML config whose [intent] section sets the estimator")
    ev.add_argument("--json", action="store_true", help="print the result as JSON (keys above)")
    ev.set_defaults(func=_eval)


def _eval(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    method = args.method or cfg.intent.method
    if method not in METHODS:
        raise ConfigError(f"{cfg.source}: intent.method = {method!r} has no intent estimate (no vision); "
                          f"use --method {'|'.join(METHODS)}")
    trials = load_trials(args.trials)
    result = evaluate(make_estimator(method, cfg.intent), trials, method)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{method}: {result['trials']} trials, accuracy {result['accuracy']:.3f}, decided {result['decided']:.3f}")
    print(f"{'spacing_m':>10} {'trials':>7} {'accuracy':>9} {'decided':>8} {'mean_doc':>9} {'mean_t_s':>9}")
    for key, s in result["by_spacing"].items():
        doc = "-" if s["mean_decision_doc"] is None else f"{s['mean_decision_doc']:.3f}"
        t = "-" if s["mean_decision_time_s"] is None else f"{s['mean_decision_time_s']:.3f}"
        print(f"{key:>10} {s['trials']:>7} {s['accuracy']:>9.3f} {s['decided']:>8.3f} {doc:>9} {t:>9}")
    return 0
