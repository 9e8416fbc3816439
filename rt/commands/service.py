"""``prosthand service install|uninstall|status``: the systemd unit for boot-time launch."""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
from pathlib import Path

from rt.config import load_config
from rt.errors import ConfigError, ProsthandError
from rt.runtime.service import UNIT_NAME, unit_path, unit_text


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "service",
        help="install, remove or inspect the systemd unit that starts the controller at boot",
        description="Manage the systemd unit (Type=notify, WatchdogSec from [service].watchdog_s, "
        "Restart=on-failure, Nice/CPUAffinity from [service], ExecStart = prosthand run --config FILE).",
    )
    ssub = p.add_subparsers(dest="service_command", metavar="ACTION", required=True)
    inst = ssub.add_parser(
        "install",
        help="write the unit (and enable it)",
        description="Write prosthand.service to /etc/systemd/system (or ~/.config/systemd/user with "
        "--user), run `systemctl daemon-reload` and `systemctl enable`. --dry-run prints the unit only. "
        'With --json prints {"unit_path", "unit", "written", "systemctl": [{"cmd", "rc", "output"}]}.',
    )
    inst.add_argument("--config", default=None, help="config TOML the service runs with (required unless --dry-run)")
    inst.add_argument("--user", action="store_true", help="install as a user unit (systemctl --user)")
    inst.add_argument("--dry-run", action="store_true", help="print the unit text, write nothing")
    inst.add_argument("--no-enable", action="store_true", help="write the unit but do not enable it")
    inst.add_argument("--no-systemctl", action="store_true", help="write the file only; run no systemctl")
    inst.add_argument("--json", action="store_true", help="print a JSON summary")
    inst.set_defaults(func=_install)
    un = ssub.add_parser(
        "uninstall",
        help="stop, disable and remove the unit",
        description='Disable/stop and delete the unit file. --json: {"unit_path", "removed", "systemctl": [...]}.',
    )
    un.add_argument("--user", action="store_true")
    un.add_argument("--no-systemctl", action="store_true", help="remove the file only; run no systemctl")
    un.add_argument("--json", action="store_true")
    un.set_defaults(func=_uninstall)
    st = ssub.add_parser(
        "status",
        help="show whether the unit is installed and its systemd state",
        description='--json: {"unit_path", "installed", "active", "enabled", "systemctl_output"} '
        "(active/enabled are systemctl's words, or null without systemctl).",
    )
    st.add_argument("--user", action="store_true")
    st.add_argument("--json", action="store_true")
    st.set_defaults(func=_status)


def _systemctl(user: bool, *args: str) -> dict:
    exe = shutil.which("systemctl")
    cmd = ["systemctl", *(["--user"] if user else []), *args]
    if exe is None:
        return {"cmd": " ".join(cmd), "rc": None, "output": "systemctl not found"}
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return {"cmd": " ".join(cmd), "rc": None, "output": str(exc)}
    return {"cmd": " ".join(cmd), "rc": proc.returncode, "output": (proc.stdout + proc.stderr).strip()}


def _install(args: argparse.Namespace) -> int:
    if args.config is None and not args.dry_run:
        raise ConfigError("service install: --config FILE is required (the unit runs `prosthand run --config FILE`)")
    cfg = load_config(args.config)  # validate before writing anything
    config_path = Path(args.config) if args.config else Path("prosthand.toml")
    text = unit_text(
        config_path,
        watchdog_s=float(cfg.service.watchdog_s),
        nice=int(cfg.service.nice),
        cpu_affinity=list(cfg.service.cpu_affinity),
        user=args.user,
    )
    path = unit_path(args.user)
    if args.dry_run:
        if args.json:
            print(json.dumps({"unit_path": str(path), "unit": text, "written": False, "systemctl": []}))
        else:
            print(f"# {path} (dry run: not written)")
            print(text, end="")
        return 0
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise ProsthandError(f"cannot write {path}: {exc} (system units need root; try --user)") from None
    calls = []
    if not args.no_systemctl:
        calls.append(_systemctl(args.user, "daemon-reload"))
        if not args.no_enable:
            calls.append(_systemctl(args.user, "enable", UNIT_NAME))
    if args.json:
        print(json.dumps({"unit_path": str(path), "unit": text, "written": True, "systemctl": calls}))
    else:
        print(f"wrote {path}")
        for c in calls:
            state = "ok" if c["rc"] == 0 else f"rc={c['rc']}: {c['output']}"
            print(f"  {c['cmd']}: {state}")
        print(f"start now with: systemctl {'--user ' if args.user else ''}start {UNIT_NAME}")
    return 0


def _uninstall(args: argparse.Namespace) -> int:
    path = unit_path(args.user)
    calls = []
    if path.exists():
        if not args.no_systemctl:
            calls.append(_systemctl(args.user, "disable", "--now", UNIT_NAME))
        try:
            path.unlink()
        except OSError as exc:
            raise ProsthandError(f"cannot remove {path}: {exc}") from None
        if not args.no_systemctl:
            calls.append(_systemctl(args.user, "daemon-reload"))
        removed = True
    else:
        removed = False
    if args.json:
        print(json.dumps({"unit_path": str(path), "removed": removed, "systemctl": calls}))
    else:
        print(f"removed {path}" if removed else f"{path}: not installed")
    return 0


def _status(args: argparse.Namespace) -> int:
    path = unit_path(args.user)
    installed = path.exists()
    active = enabled = None
    output = ""
    if shutil.which("systemctl") is not None:
        a = _systemctl(args.user, "is-active", UNIT_NAME)
        e = _systemctl(args.user, "is-enabled", UNIT_NAME)
        active = a["output"].splitlines()[-1] if a["output"] else None
        enabled = e["output"].splitlines()[-1] if e["output"] else None
        if installed:
            output = _systemctl(args.user, "status", "--no-pager", "--lines=10", UNIT_NAME)["output"]
    if args.json:
        print(json.dumps({"unit_path": str(path), "installed": installed, "active": active, "enabled": enabled, "systemctl_output": output}))
    else:
        print(f"{path}: {'installed' if installed else 'not installed'}; active={active} enabled={enabled}")
        if output:
            print(output)
    return 0
