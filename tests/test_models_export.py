"""tools/export_models.py: plugin discovery and manifest writing (no converter run here)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from tests.conftest import load_module

ROOT = Path(__file__).resolve().parents[1]


def _tool():
    return load_module(ROOT / "tools" / "export_models.py", "export_models")


def test_every_exporter_module_is_found() -> None:
    found = _tool().exporters()
    assert "nanodet" in found
    for stem, module in found.items():
        assert callable(module.export), stem
    assert not any(stem.startswith("_") for stem in found)


def test_shipped_manifest_round_trips_through_the_writer() -> None:
    tool = _tool()
    text = (ROOT / "models_onnx" / "manifest.toml").read_text(encoding="utf-8")
    models = tomllib.loads(text)["models"]
    rendered = tool.render_manifest(models)
    assert tomllib.loads(rendered)["models"] == models
    assert rendered.startswith(tool.HEADER)


def test_writer_escapes_and_nests() -> None:
    tool = _tool()
    models = {"m": {"file": "m.onnx", "notes": 'a "quoted"\\ note', "inputs": [{"name": "x", "shape": [1, 3]}],
                    "source": {"registry": "npm", "flag": True}}}
    assert tomllib.loads(tool.render_manifest(models))["models"] == models
