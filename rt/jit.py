"""The two numba decorators every kernel of the project is compiled with.

- ``kernel``: ``numba.njit(cache=True, nogil=True)``, callable from Python.
- ``helper``: the same for functions that only jitted code calls, compiled without the
  CPython and cfunc wrappers (numba's ``no_cpython_wrapper`` / ``no_cfunc_wrapper``
  target options). The wrapper that unboxes Python arguments is ~0.1 s of LLVM work per
  function on a small core; with an empty numba cache (a cold start) those seconds are
  start-up time. Calling a helper from Python raises ``TypeError`` (without the wrapper
  numba would crash); tests reach a helper through a kernel or a small ``numba.njit``
  trampoline.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numba
from numba.core import config
from numba.core.registry import CPUDispatcher

_OPTIONS: dict[str, Any] = {"cache": True, "nogil": True}


def kernel(fn: Callable[..., Any]) -> Any:
    """A kernel callable from Python (and from other kernels)."""
    return numba.njit(**_OPTIONS)(fn)


class HelperDispatcher(CPUDispatcher):
    """A CPU dispatcher with no Python entry point (see the module docstring)."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        raise TypeError(
            f"{self.py_func.__module__}.{self.py_func.__qualname__} is a jitted helper (rt.jit.helper) with no "
            "Python entry point: call it from jitted code"
        )


def helper(fn: Callable[..., Any]) -> Any:
    """A function only jitted code calls: no Python-side wrappers are compiled."""
    if config.DISABLE_JIT:
        return fn
    disp = HelperDispatcher(
        py_func=fn, locals={}, targetoptions={"nogil": True, "no_cpython_wrapper": True, "no_cfunc_wrapper": True}
    )
    disp.enable_caching()
    return disp
