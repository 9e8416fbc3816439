"""``prosthand profile ... --json`` in a child process, for the benchmarks that compare
profile runs (``bench_record.py``, ``bench_realpath.py``): one parsed JSON document a run,
or SystemExit with the child's last stderr line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def profile_json(args: list[str], who: str = "profile") -> dict:
    """The JSON document of ``prosthand profile *args --json`` (run from the project root)."""
    res = subprocess.run([sys.executable, "-m", "rt", "profile", *args, "--json"], cwd=ROOT, capture_output=True,
                         text=True, check=False)
    if res.returncode != 0 or not res.stdout.strip():
        raise SystemExit(f"{who}: profile failed ({res.returncode}): {res.stderr.strip().splitlines()[-1:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])
