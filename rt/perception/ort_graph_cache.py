"""Cache of onnxruntime-optimised graphs (the "offline-optimised" model), one file per key.

onnxruntime optimises a graph at every session creation (constant folding, fusions and,
at level ``all``, the NCHWc layout transform of the convolutions). ``OnnxSession`` with
``graph_cache=DIR`` saves the optimised graph once (``SessionOptions.optimized_model_filepath``)
and later sessions load it with optimisation off, which skips that work at start-up.

The file is hardware specific (onnxruntime says so for level ``all``), so the key holds
everything the optimised graph depends on: the source model's sha256, the onnxruntime
version, the optimisation level, the free-dimension overrides and this CPU's model name
and feature flags. A file with another key is never read; a file that fails to load is
deleted and rebuilt. Files are written to a temporary name and renamed (atomic), so two
processes starting together never read half a file. Nothing is downloaded: the cache only
ever holds graphs this machine produced from the shipped models. At most
``KEEP_PER_MODEL`` graphs of one model are kept (15 MB each for the detector): saving a new
one deletes the oldest.
"""

from __future__ import annotations

import hashlib
import os
import platform
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path

import onnxruntime as ort

from rt.perception.models import cached_sha256

AUTO = "auto"
KEEP_PER_MODEL = 4  # saved graphs kept per source model (sizes, onnxruntime versions); oldest go


def default_dir() -> Path:
    """``$XDG_CACHE_HOME/prosthand/ort`` (``~/.cache/prosthand/ort``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "prosthand" / "ort"


def resolve_dir(setting: str | os.PathLike[str] | None) -> Path | None:
    """The cache folder for a config value: ``""``/None = off, ``"auto"`` = ``default_dir()``."""
    if setting is None or os.fspath(setting) == "":
        return None
    if os.fspath(setting) == AUTO:
        return default_dir()
    return Path(setting).expanduser()


@lru_cache(maxsize=1)
def cpu_signature() -> str:
    """CPU model name and feature flags (the optimised graph's kernels depend on them)."""
    model, flags = platform.processor(), ""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace").splitlines():
            key = line.split(":", 1)[0].strip()
            if key == "model name" and not model:
                model = line.split(":", 1)[1].strip()
            elif key in ("flags", "Features") and not flags:
                flags = line.split(":", 1)[1].strip()
    except OSError:
        pass
    return f"{platform.machine()}|{model}|{flags}"


def cache_key(model: Path, optimization: str, dims: Mapping[str, int] | None = None) -> str:
    parts = [
        cached_sha256(model),
        ort.__version__,
        optimization,
        ",".join(f"{k}={int(v)}" for k, v in sorted((dims or {}).items())),
        cpu_signature(),
    ]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:24]


def cached_graph_path(folder: Path, model: Path, optimization: str, dims: Mapping[str, int] | None = None) -> Path:
    """Where the optimised graph of ``model`` with these settings lives in ``folder``."""
    return folder / f"{model.stem}-{cache_key(model, optimization, dims)}.onnx"


def prune(folder: Path, model: Path, keep: Path, limit: int = KEEP_PER_MODEL) -> list[Path]:
    """Delete the oldest saved graphs of ``model`` beyond ``limit`` (never ``keep``); the
    deleted paths. A graph that cannot be deleted is left."""
    files = sorted(folder.glob(f"{model.stem}-*.onnx"), key=lambda p: p.stat().st_mtime, reverse=True)
    gone = []
    for p in [f for f in files if f != keep][max(0, limit - 1):]:
        try:
            p.unlink()
            gone.append(p)
        except OSError:
            pass
    return gone
