"""Regenerate every shipped ONNX model from the registries and rewrite models_onnx/manifest.toml.

Plugin rule: every ``tools/export/*.py`` whose name does not start with ``_`` and that
defines ``export(out_dir) -> list[dict]`` is an exporter. Each returned dict is one
manifest entry: key ``name`` plus the fields of its ``[models.NAME]`` table (layout
in the manifest header and docs/models.md); nested dicts become sub-tables. The
exporter writes its files into ``out_dir`` and fills ``sha256`` (this tool fills
it when missing). Entries of exporters that were not run (``--only``) are kept.

Run in the converter environment (tensorflow-cpu, tf2onnx, onnx, onnxruntime; npm on PATH):

    python3.11 -m venv .venv-export
    .venv-export/bin/pip install tensorflow-cpu==2.22.0 tf2onnx==1.17.0 onnx onnxruntime numpy
    .venv-export/bin/python tools/export_models.py            # all exporters
    .venv-export/bin/python tools/export_models.py --only nanodet
    .venv/bin/python tools/export_models.py --only nanodet_int8   # needs only the project's venv

An exporter may set ``REQUIRES`` (module names it imports; default ``("tf2onnx",)``).
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import sys
import tomllib
from pathlib import Path
from types import ModuleType
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
EXPORT_DIR = ROOT / "tools" / "export"
DEFAULT_OUT = ROOT / "models_onnx"

HEADER = """\
# Manifest of the ONNX models the runtime loads. One [models.<name>] table per model.
# The runtime checks `sha256` of `file` (relative to this folder) at load and refuses a
# mismatching file. Regenerate every file with `tools/export_models.py`.
#
# Layout of an entry:
# [models.NAME]
# file = "NAME.onnx"
# sha256 = "<hex>"
# head = "<format of the outputs: yolox | yolov5 | yolov8 | nanodet | mediapipe-palm | mediapipe-landmark | ...>"
# license = "<SPDX id>"
# inputs = [{ name = "...", shape = [..], dtype = "float32", layout = "NHWC|NCHW", notes = "..." }]
# outputs = [{ name = "...", shape = [..], dtype = "float32" }]
# classes = "<file with class names, one per line>"          (detectors only)
# [models.NAME.source]
# registry = "pypi | npm"; package = "..."; version = "..."; file = "<path inside the package>"; sha256 = "<hex of that file>"
# [models.NAME.converter]
# name = "tflite2onnx | tf2onnx | ..."; version = "..."; opset = N; rewrites = ["<exact graph rewrites applied after conversion>"]
"""


def exporters() -> dict[str, ModuleType]:
    """The exporter modules of tools/export/, by file stem, in name order."""
    found: dict[str, ModuleType] = {}
    for path in sorted(EXPORT_DIR.glob("*.py")):
        if path.name.startswith("_"):
            continue
        spec = importlib.util.spec_from_file_location(f"prosthand_export_{path.stem}", path)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        if callable(getattr(module, "export", None)):
            found[path.stem] = module
    return found


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML: {v!r}")


def _table(prefix: str, body: dict[str, Any], lines: list[str]) -> None:
    lines.append(f"[{prefix}]")
    subs = {k: v for k, v in body.items() if isinstance(v, dict)}
    for k, v in body.items():
        if k not in subs:
            lines.append(f"{k} = {_value(v)}")
    for k, v in subs.items():
        _table(f"{prefix}.{k}", v, lines)


def render_manifest(models: dict[str, dict[str, Any]]) -> str:
    lines = [HEADER.rstrip("\n")]
    for name in models:
        lines.append("")
        _table(f"models.{name}", models[name], lines)
    text = "\n".join(lines) + "\n"
    tomllib.loads(text)  # refuse to write what would not load back
    return text


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="models folder (default models_onnx/)")
    parser.add_argument("--only", action="append", default=[], metavar="MODULE", help="run only this exporter (repeatable)")
    parser.add_argument("--list", action="store_true", help="list the exporters and exit")
    args = parser.parse_args(argv)
    mods = exporters()
    if args.list:
        for stem, m in mods.items():
            print(f"{stem}: {(m.__doc__ or '').strip().splitlines()[0]}")
        return 0
    unknown = [o for o in args.only if o not in mods]
    if unknown:
        print(f"export_models: unknown exporter(s) {unknown}; known: {list(mods)}", file=sys.stderr)
        return 2
    selected = args.only or list(mods)
    # an exporter's REQUIRES names the modules it imports (default: the converter, tf2onnx)
    needed = sorted({r for stem in selected for r in getattr(mods[stem], "REQUIRES", ("tf2onnx",))})
    missing = [r for r in needed if importlib.util.find_spec(r) is None]
    if missing:
        print(f"export_models: {', '.join(missing)} not installed in this interpreter; run it with "
              ".venv-export/bin/python (see the docstring)", file=sys.stderr)
        return 2
    out: Path = args.out
    manifest = out / "manifest.toml"
    models: dict[str, dict[str, Any]] = {}
    if manifest.exists():
        models = dict(tomllib.loads(manifest.read_text(encoding="utf-8")).get("models", {}))
    for stem in selected:
        print(f"export_models: {stem} ...", flush=True)
        for entry in mods[stem].export(out):
            entry = dict(entry)
            name = entry.pop("name")
            entry.setdefault("sha256", _sha256(out / entry["file"]))
            models[name] = entry
            print(f"  {name}: {entry['file']} sha256 {entry['sha256']}")
    manifest.write_text(render_manifest(models), encoding="utf-8")
    print(f"export_models: wrote {manifest} ({len(models)} models)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
