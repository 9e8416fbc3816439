"""Start-up self-test: model hashes, camera, hand ping - each check timed and reported.

A check is a named callable returning a short detail string and raising on failure.
``run_selftest(checks)`` runs all of them (a failing check does not stop the others) and
returns a ``SelfTestResult``; ``.report(stream)`` writes one line per check (to stderr,
which systemd puts in the journal) and ``.to_dict()`` is the report's ``"selftest"`` key:
{"ok": bool, "checks": [{"name", "ok", "detail", "ms"}]}.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO


@dataclass(frozen=True)
class CheckResult:
    name: str
    ok: bool
    detail: str
    ms: float


@dataclass
class SelfTestResult:
    checks: list[CheckResult] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    @property
    def failures(self) -> list[CheckResult]:
        return [c for c in self.checks if not c.ok]

    def report(self, stream: TextIO | None = None) -> None:
        out = stream if stream is not None else sys.stderr
        for c in self.checks:
            mark = "ok  " if c.ok else "FAIL"
            print(f"selftest {mark} {c.name}: {c.detail} ({c.ms:.1f} ms)", file=out)

    def to_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "checks": [{"name": c.name, "ok": c.ok, "detail": c.detail, "ms": round(c.ms, 2)} for c in self.checks],
        }


def run_selftest(checks: list[tuple[str, Callable[[], str]]]) -> SelfTestResult:
    result = SelfTestResult()
    for name, fn in checks:
        t = time.perf_counter()
        try:
            detail = fn()
            ok = True
        except Exception as exc:  # noqa: BLE001 - every failure is reported, none is fatal here
            detail = f"{type(exc).__name__}: {exc}"
            ok = False
        result.checks.append(CheckResult(name, ok, str(detail), (time.perf_counter() - t) * 1e3))
    return result


def check_models(names: list[str]) -> Callable[[], str]:
    """Every named model exists and matches its manifest sha256."""

    def check() -> str:
        from rt.perception.models import model_path

        paths = [model_path(n) for n in names]
        return ", ".join(f"{n} -> {p.name}" for n, p in zip(names, paths, strict=True)) + " (sha256 ok)"

    return check


def check_hand(hand: Any) -> Callable[[], str]:
    """The hand answers a ping over its bus."""

    def check() -> str:
        answer = hand.ping()
        if answer is False:
            raise RuntimeError("hand did not answer the ping")
        return f"ping ok ({answer})" if answer not in (None, True) else "ping ok"

    return check


def check_camera(camera: Any, timeout_s: float = 2.0) -> Callable[[], str]:
    """The (open) camera delivers a frame within ``timeout_s``."""

    def check() -> str:
        frame = camera.read(timeout_s)
        h, w = frame.depth.shape
        valid = float((frame.depth > 0).mean())
        return f"frame {frame.index}: {w}x{h}, {valid:.0%} valid depth"

    return check
