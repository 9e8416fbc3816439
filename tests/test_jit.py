"""rt.jit: helpers compile without Python wrappers, refuse Python calls, and work from kernels."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from rt.geometry.support_plane import _d2
from rt.jit import HelperDispatcher, helper, kernel


@helper
def _twice(a: np.ndarray, i: int) -> float:
    return 2.0 * a[i]


@kernel
def _sum_twice(a: np.ndarray) -> float:
    s = 0.0
    for i in range(a.shape[0]):
        s += _twice(a, i)
    return s


def test_helper_called_from_a_kernel() -> None:
    assert _sum_twice(np.arange(4.0)) == 12.0


def test_helper_refuses_python_calls_with_a_clear_error() -> None:
    with pytest.raises(TypeError, match=r"_twice is a jitted helper"):
        _twice(np.arange(4.0), 1)
    with pytest.raises(TypeError, match=r"support_plane\._d2 is a jitted helper"):
        _d2(np.zeros((3, 3)), 0, 1)


def test_helper_has_no_python_wrapper() -> None:
    assert isinstance(_twice, HelperDispatcher)
    opts = _twice.targetoptions
    assert opts["no_cpython_wrapper"] and opts["no_cfunc_wrapper"]


def _jitted_functions(tree: ast.Module) -> dict[str, ast.FunctionDef]:
    out = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            for dec in node.decorator_list:
                if isinstance(dec, ast.Name) and dec.id in ("helper", "kernel"):
                    out[node.name] = node
    return out


def test_no_jitted_call_passes_an_int_or_bool_literal() -> None:
    """numba compiles a callee once per distinct Literal[int] argument (each one ~0.1-0.5 s
    of cold start): jitted code passes np.int64(...) or a variable instead."""
    root = Path(__file__).resolve().parents[1] / "rt"
    modules = {p: ast.parse(p.read_text()) for p in root.rglob("*.py")}
    jitted: set[str] = set()
    for tree in modules.values():
        jitted |= set(_jitted_functions(tree))
    bad = []
    for path, tree in modules.items():
        for name, fn in _jitted_functions(tree).items():
            for call in ast.walk(fn):
                if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and call.func.id in jitted):
                    continue
                args = list(call.args) + [k.value for k in call.keywords]
                lits = [a for a in args if isinstance(a, ast.Constant) and isinstance(a.value, (int, bool))]
                if lits:
                    bad.append(f"{path.relative_to(root.parent)}:{call.lineno} {name} -> {call.func.id}")
    assert bad == []
