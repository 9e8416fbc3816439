"""The model manifest (``models_onnx/manifest.toml``) and hash-checked model paths.

``model_path(name)`` returns the file of manifest entry ``[models.NAME]`` after
checking its sha256 (a mismatching or missing file raises ``ModelError`` naming
the file, the expected and the actual hash). A plain ``.onnx`` path (anything
ending in ``.onnx`` or containing a path separator) is accepted as is, after
checking that it exists. The layout of an entry is documented at the top of the
manifest and in ``docs/models.md``.
"""

from __future__ import annotations

import hashlib
import os
import re
import tomllib
from pathlib import Path
from typing import Any

import models_onnx
from rt.errors import ModelError

MODELS_DIR = Path(models_onnx.__file__).resolve().parent
MANIFEST = MODELS_DIR / "manifest.toml"

# (path, size, mtime_ns) -> sha256 of files already hashed in this process
_hash_cache: dict[tuple[str, int, int], str] = {}


def sha256_file(path: str | os.PathLike[str]) -> str:
    """Hex sha256 of a file (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def cached_sha256(path: str | os.PathLike[str]) -> str:
    """``sha256_file`` remembered per (path, size, mtime) for the rest of the process."""
    path = Path(path)
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    digest = _hash_cache.get(key)
    if digest is None:
        digest = sha256_file(path)
        _hash_cache[key] = digest
    return digest


def load_manifest(manifest: str | os.PathLike[str] | None = None) -> dict[str, dict[str, Any]]:
    """All ``[models.*]`` tables of the manifest, by name."""
    path = Path(manifest) if manifest is not None else MANIFEST
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ModelError(f"model manifest not found: {path}") from None
    except UnicodeDecodeError as exc:
        raise ModelError(f"{path}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"{path}: not valid TOML: {exc}") from None
    models = data.get("models", {})
    if not isinstance(models, dict):
        raise ModelError(f"{path}: [models] must be a table, got {_short(models)}")
    return models


def model_names(manifest: str | os.PathLike[str] | None = None) -> list[str]:
    return sorted(load_manifest(manifest))


def is_plain_path(name_or_path: str | os.PathLike[str]) -> bool:
    s = os.fspath(name_or_path)
    return s.endswith(".onnx") or os.sep in s or (os.altsep is not None and os.altsep in s)


def model_entry(name: str, manifest: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """The manifest table ``[models.NAME]`` (a dict); ModelError naming the known names if absent."""
    models = load_manifest(manifest)
    entry = models.get(name)
    if not isinstance(entry, dict):
        known = ", ".join(sorted(models)) or "none"
        raise ModelError(f"{where_of(manifest)}: no model named {name!r} (known: {known})")
    for key in ("file", "sha256"):
        if not isinstance(entry.get(key), str):
            raise ModelError(f"{where_of(manifest)}: [models.{name}] needs a string key {key!r}, "
                             f"got {_short(entry.get(key))}")
    if not re.fullmatch(r"[0-9a-fA-F]{64}", entry["sha256"]):
        raise ModelError(f"{where_of(manifest)}: [models.{name}] sha256 = {_short(entry['sha256'])} "
                         f"({len(entry['sha256'])} characters): expected 64 hex digits")
    return entry


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def where_of(manifest: str | os.PathLike[str] | None) -> Path:
    return Path(manifest) if manifest is not None else MANIFEST


def entry_file(name: str, key: str = "file", manifest: str | os.PathLike[str] | None = None) -> Path:
    """A file named by key ``key`` of entry NAME, relative to the manifest's folder."""
    entry = model_entry(name, manifest)
    value = entry.get(key)
    if not isinstance(value, str) or not value:
        raise ModelError(f"{where_of(manifest)}: [models.{name}] has no {key!r}")
    return where_of(manifest).resolve().parent / value


def verify_file(path: Path, expected_sha256: str) -> Path:
    """Return ``path`` if it exists and hashes to ``expected_sha256``; ModelError otherwise."""
    if not path.is_file():
        raise ModelError(f"model file missing: {path} (expected sha256 {expected_sha256})")
    actual = cached_sha256(path)
    if actual != expected_sha256.lower():
        raise ModelError(
            f"model file {path} does not match its manifest: expected sha256 "
            f"{expected_sha256}, actual {actual}; regenerate it with tools/export_models.py"
        )
    return path


def model_path(name_or_path: str | os.PathLike[str], manifest: str | os.PathLike[str] | None = None) -> Path:
    """The verified file of manifest entry NAME, or a plain ``.onnx`` path that exists."""
    if is_plain_path(name_or_path):
        p = Path(name_or_path)
        if not p.is_file():
            raise ModelError(f"ONNX model not found: {p}")
        return p
    name = os.fspath(name_or_path)
    entry = model_entry(name, manifest)
    return verify_file(entry_file(name, "file", manifest), entry["sha256"])


def classes_file(name: str, manifest: str | os.PathLike[str] | None = None) -> Path:
    """The class-name file of a detector entry (key ``classes``)."""
    return entry_file(name, "classes", manifest)


def load_class_names(path: str | os.PathLike[str]) -> list[str]:
    """Class names, one per line (index = class id); blank lines at the end are ignored."""
    p = Path(path)
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise ModelError(f"class-name file not found: {p}") from None
    except UnicodeDecodeError as exc:
        raise ModelError(f"class-name file {p} is not UTF-8 text: {exc}") from None
    while lines and not lines[-1].strip():
        lines.pop()
    names = [line.strip() for line in lines]
    if not names:
        raise ModelError(f"class-name file {p} is empty")
    for i, n in enumerate(names):
        if not n:
            raise ModelError(f"class-name file {p}: line {i + 1} is blank")
    return names
