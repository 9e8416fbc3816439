"""``prosthand config check FILE`` and ``prosthand config show``."""

from __future__ import annotations

import argparse
import json

from rt.config import PAPER_OVERRIDES, default_toml, load_config


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="validate or print the TOML configuration")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    check = csub.add_parser(
        "check",
        help="validate a config file; names every bad key",
        description="Validate FILE. Exit 0 and print the merged config as JSON "
        '({"ok": true, "source": FILE, "config": {section: {key: value}}}) with --json; '
        "exit 1 with one line naming every bad key otherwise.",
    )
    check.add_argument("file")
    check.add_argument("--json", action="store_true", help="print the merged config as JSON")
    check.set_defaults(func=_check)
    show = csub.add_parser("show", help="print the default configuration as commented TOML",
                           description="Print every key with its default as commented TOML (a config file to "
                           "edit). --paper: the paper's methods in place of this project's defaults where they "
                           "differ (intent.method mtr-gie, no pre-shape or lead, the direct "
                           "handover, one-speed closing, per-DOF force locks, whole-frame detection without "
                           "depth proposals), each marked with its default.")
    show.add_argument("--paper", action="store_true", help="the paper's methods (to reproduce its results)")
    show.set_defaults(func=_show)


def _check(args: argparse.Namespace) -> int:
    cfg = load_config(args.file)
    if args.json:
        print(json.dumps({"ok": True, "source": cfg.source, "config": cfg.as_dict()}))
    else:
        print(f"{args.file}: ok")
    return 0


def _show(args: argparse.Namespace) -> int:
    print(default_toml(PAPER_OVERRIDES if args.paper else None))
    return 0
