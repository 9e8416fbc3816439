"""Sessions: the per-frame pipeline (``pipeline``), a trial's phases and metrics
(``trial``), the session's start-up, trials and shutdown (``session``), ``report.json``
and the report folder (``report``, ``plots``). A session runs on a rig (``rt.rigs``)."""

from __future__ import annotations

from rt.session.report import events_summary, write_report
from rt.session.session import RunOptions, Session

__all__ = ["RunOptions", "Session", "events_summary", "write_report"]
