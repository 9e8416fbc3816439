"""Pin the calling thread to CPUs (Linux: ``sched_setaffinity`` with pid 0 acts on the
calling thread only, not the process).

The object detector's worker thread pins itself with ``pin_current_thread(cpus)`` so that,
on a 2-core machine, the control loop keeps the other core; onnxruntime's own pool threads
(``threads`` >= 2) are pinned by onnxruntime (``OnnxSession(thread_affinity=...)``).
"""

from __future__ import annotations

import os
from collections.abc import Iterable


def pin_current_thread(cpus: Iterable[int]) -> bool:
    """Restrict the calling thread to ``cpus``; False (nothing changed) when ``cpus`` is
    empty or the platform has no ``sched_setaffinity``. A CPU the machine does not have is a
    ``ValueError`` naming it."""
    wanted = {int(c) for c in cpus}
    if not wanted or not hasattr(os, "sched_setaffinity"):
        return False
    allowed = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else set()
    have = set(range(os.cpu_count() or 1)) | allowed
    missing = sorted(wanted - have)
    if missing:
        raise ValueError(f"CPU ids {missing} do not exist on this machine (CPUs: {sorted(have)})")
    os.sched_setaffinity(0, wanted)
    return True
