"""Helpers every exporter needs: run a converter/packaging command, hash a file."""

from __future__ import annotations

import hashlib
import os
import subprocess
from pathlib import Path


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def run_tool(cmd: list[str], what: str, cwd: Path | None = None) -> str:
    """Run ``cmd``; its stdout, or RuntimeError naming ``what`` with the output's tail.

    tf2onnx names folded constants in set-iteration order: a fixed hash seed makes the
    converted file byte-reproducible."""
    env = dict(os.environ, PYTHONHASHSEED="0", TF_CPP_MIN_LOG_LEVEL="2")
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-15:]
        raise RuntimeError(f"{what} failed (exit {proc.returncode}): {' '.join(cmd)}\n" + "\n".join(tail))
    return proc.stdout
