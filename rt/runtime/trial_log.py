"""Finished trials of a session: on disk as they end, summarised in memory, bounded.

A session of hours (a patient session, ``prosthand service``, ``prosthand profile``) must
not grow memory per trial, and a session that dies must not lose the trials it finished.
``TrialLog`` therefore

* appends each finished trial as one JSON line to ``trials.jsonl`` in the report folder
  (flushed and fsync'ed between trials, when no deadline runs), when there is a folder;
* keeps a running summary (counts, sums, and one float per trial for the R² median:
  8 bytes a trial, ~6 kB for an hour of trials);
* holds full records in memory only up to ``keep`` (the most recent ones); with a file,
  the report reads every trial back from it.

``records()`` gives every trial when there is a file or nothing was dropped, else the last
``keep`` (``dropped`` says how many are not held).
"""

from __future__ import annotations

import json
import math
import os
from array import array
from collections import deque
from pathlib import Path
from statistics import median
from typing import IO, Any

from rt.runtime.events import open_log_file
from rt.runtime.jsonout import json_safe

TRIALS_FILE = "trials.jsonl"


class TrialLog:
    def __init__(self, path: Path | None = None, keep: int | None = None) -> None:
        self.path = path
        self.keep = keep
        self._recent: deque[dict[str, Any]] = deque(maxlen=keep)
        self._fh: IO[str] | None = None
        if path is not None:
            self._fh = open_log_file(path, f"report folder {path.parent}")
        self.count = 0
        self.dropped = 0
        self._judged = 0
        self._successes = 0
        self._decided = 0
        self._decided_right = 0
        self._r2 = array("d")
        self._r2_contact = array("d")
        self._rmse_sum = 0.0
        self._rmse_n = 0
        self._dur_sum = 0.0
        self._dur_sq = 0.0
        self._dur_n = 0
        self.write_errors = 0

    # ------------------------------------------------------------------ writing
    def add(self, record: dict[str, Any]) -> None:
        """One finished trial (``TrialRecord.to_dict()``)."""
        self.count += 1
        if self.keep is not None and len(self._recent) == self.keep:
            self.dropped += 1
        self._recent.append(record)
        success = record.get("success")
        if success is not None:
            self._judged += 1
            self._successes += bool(success)
        if record.get("intended") is not None:
            self._decided += 1
            correct = record.get("intent_correct")  # by identity where the rig knows it
            self._decided_right += correct if correct is not None else record.get("decided") == record.get("intended")
        r2 = record.get("r2")
        if r2 is not None and math.isfinite(r2):
            self._r2.append(float(r2))
        r2a = record.get("r2_to_contact")
        if r2a is not None and math.isfinite(r2a):
            self._r2_contact.append(float(r2a))
        rmse = record.get("rmse_deg")
        if rmse is not None and math.isfinite(rmse):
            self._rmse_sum += float(rmse)
            self._rmse_n += 1
        dur = record.get("duration_s")
        if dur is not None and math.isfinite(dur):
            self._dur_sum += float(dur)
            self._dur_sq += float(dur) ** 2
            self._dur_n += 1
        if self._fh is not None:
            try:
                self._fh.write(json.dumps(json_safe(record), separators=(",", ":")) + "\n")
                self._fh.flush()
                os.fsync(self._fh.fileno())
            except OSError:
                self.write_errors += 1  # the disk filled up: the summary and the held records go on

    def close(self) -> None:
        if self._fh is not None:
            try:
                self._fh.close()
            except OSError:
                self.write_errors += 1
            self._fh = None

    # ------------------------------------------------------------------ reading
    @property
    def _complete_on_disk(self) -> bool:
        return self.path is not None and self.write_errors == 0

    @property
    def not_held(self) -> int:
        """Trials finished but not in ``records()``."""
        return 0 if self._complete_on_disk else self.dropped

    def records(self) -> list[dict[str, Any]]:
        """Every trial (read back from the file when there is one), else the held ones."""
        if self._complete_on_disk:
            with self.path.open(encoding="utf-8") as fh:  # add() flushed every line
                return [json.loads(line) for line in fh if line.strip()]
        return list(self._recent)

    def summary(self) -> dict[str, Any]:
        r2 = self._r2
        n = len(r2)
        mean_d = self._dur_sum / self._dur_n if self._dur_n else None
        std_d = math.sqrt(max(self._dur_sq / self._dur_n - mean_d * mean_d, 0.0)) if mean_d is not None else None
        return {
            "trials": self.count,
            "successes": self._successes,
            "success_rate": self._successes / self._judged if self._judged else None,
            "intent_accuracy": self._decided_right / self._decided if self._decided else None,
            "r2_mean": sum(r2) / n if n else None,
            "r2_median": median(r2) if n else None,
            "r2_to_contact_median": median(self._r2_contact) if self._r2_contact else None,
            "rmse_deg_mean": self._rmse_sum / self._rmse_n if self._rmse_n else None,
            "duration_s_mean": mean_d,
            "duration_s_std": std_d,
        }

