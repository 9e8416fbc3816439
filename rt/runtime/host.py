"""Facts about the host a session runs on: CPU model and cores, the boot-time clock, and
this process's start time (the zero of the start-up figures)."""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path
from typing import Any


def cpu_info() -> dict[str, Any]:
    """``{cpu_model, cores, usable_cores, python, platform}`` (reports say where they ran)."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        usable = os.cpu_count() or 0
    return {"cpu_model": model, "cores": os.cpu_count() or 0, "usable_cores": usable,
            "python": platform.python_version(), "platform": platform.platform()}


def boottime_s() -> float:
    """Seconds since boot (CLOCK_BOOTTIME; the time base of a process's start time)."""
    clk = getattr(time, "CLOCK_BOOTTIME", time.CLOCK_MONOTONIC)
    return time.clock_gettime(clk)


def process_start_boottime_s() -> float | None:
    """Start time of this process in CLOCK_BOOTTIME seconds (from /proc/self/stat)."""
    try:
        fields = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
        return int(fields[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None
