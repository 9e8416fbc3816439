"""``make bench``: run every benchmark script and print its table.

Each ``tools/bench_<name>.py`` is run as its own process (so numba/onnxruntime
thread pools and caches do not interfere), in the order below. The 10-minute
real-time soak is ``python tools/bench_runtime.py --minutes 10``; ``make bench``
runs it for one minute.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from pathlib import Path

TOOLS = Path(__file__).resolve().parent
ORDER = [
    ("bench_bridge.py", []),
    ("bench_models.py", []),
    ("bench_tracker.py", []),
    ("bench_zoom.py", []),
    ("bench_proposals.py", []),
    ("bench_detector_coldstart.py", ["--repeats", "1"]),
    ("bench_hand.py", []),
    ("bench_kernels.py", []),
    ("bench_gesture.py", []),
    ("bench_intent.py", []),
    ("bench_grip.py", []),
    ("bench_sim_render.py", []),
    ("bench_runtime.py", ["--minutes", "1"]),
    ("bench_record.py", ["--pairs", "2"]),
    ("bench_realpath.py", ["--runs", "1"]),
]


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main() -> int:
    print(f"# prosthand benchmarks on {_cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    failed = []
    for script, extra in ORDER:
        path = TOOLS / script
        if not path.exists():
            print(f"\n## {script}: not present")
            failed.append(script)
            continue
        print(f"\n## {script} {' '.join(extra)}", flush=True)
        rc = subprocess.call([sys.executable, str(path), *extra], cwd=TOOLS.parent)
        if rc != 0:
            failed.append(script)
            print(f"!! {script} exited {rc}")
    if failed:
        print(f"\nfailed or missing: {', '.join(failed)}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
