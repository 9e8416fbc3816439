"""One onnxruntime session wrapper for every model: fixed shapes, preallocated I/O.

``OnnxSession(path, threads=2, warmup=1)`` opens a model on the CPU execution
provider with ``threads`` intra-op threads, reads the input shape(s) from the
model, allocates one numpy buffer per input (``.inputs[name]``, ``.input`` is the
first) and one per output (``.outputs[name]``), and binds all of them with IO
binding. ``run()`` executes the model reading the input buffers in place and
writing into the output buffers in place; it returns the same dict of the same
arrays every call, so a steady-state caller allocates nothing on the Python side.
Fill ``.input`` in place (``session.input[...] = x`` or ``np.copyto``); never
rebind the attribute.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
import onnxruntime as ort

from rt.errors import ModelError

_ORT_TYPES: dict[str, type[np.generic]] = {
    "tensor(float)": np.float32,
    "tensor(float16)": np.float16,
    "tensor(double)": np.float64,
    "tensor(int8)": np.int8,
    "tensor(uint8)": np.uint8,
    "tensor(int16)": np.int16,
    "tensor(uint16)": np.uint16,
    "tensor(int32)": np.int32,
    "tensor(uint32)": np.uint32,
    "tensor(int64)": np.int64,
    "tensor(uint64)": np.uint64,
    "tensor(bool)": np.bool_,
}


def _resolve(path: str | os.PathLike[str]) -> Path:
    """A file path, or a manifest name resolved (and hash-checked) through rt.perception.models."""
    p = Path(path)
    if p.suffix == ".onnx" or p.exists() or os.sep in str(path):
        if not p.is_file():
            raise ModelError(f"ONNX model not found: {p}")
        return p
    from rt.perception.models import model_path

    return model_path(str(path))


def _dtype(type_str: str, model: Path, name: str) -> type[np.generic]:
    try:
        return _ORT_TYPES[type_str]
    except KeyError:
        raise ModelError(f"{model}: tensor {name!r} has unsupported type {type_str}") from None


OPTIMIZATION_LEVELS: dict[str, ort.GraphOptimizationLevel] = {
    "disable": ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
    "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
    "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
    "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
}
EXECUTION_MODES = {"sequential": ort.ExecutionMode.ORT_SEQUENTIAL, "parallel": ort.ExecutionMode.ORT_PARALLEL}


def affinity_string(cpus: Sequence[int], threads: int) -> str:
    """onnxruntime's ``session.intra_op_thread_affinities`` for ``threads`` intra-op threads:
    the ``threads - 1`` pool threads (the calling thread is the first intra-op thread and is
    not pinned by onnxruntime) get one CPU each, taken from ``cpus`` in turn, written
    1-based as onnxruntime wants (``"2;1"``)."""
    ids = [int(c) for c in cpus]
    if not ids or threads < 2:
        return ""
    if any(c < 0 for c in ids):
        raise ModelError(f"thread affinity CPU ids must be >= 0, got {ids}")
    return ";".join(str(ids[i % len(ids)] + 1) for i in range(threads - 1))


class OnnxSession:
    """An onnxruntime CPU session with fixed shapes and preallocated, IO-bound buffers.

    Args:
        path: an ``.onnx`` file, or a name in ``models_onnx/manifest.toml``.
        threads: intra-op threads (``[models] threads``). 1 = the whole run happens on the
            calling thread, no pool thread exists.
        warmup: runs at construction (on zeros) so the first real call is not slow.
        input_shapes: shapes for inputs whose model shape has symbolic dimensions
            other than a leading batch dimension (which is fixed to 1).
        spinning: let idle onnxruntime threads spin (lower latency, burns CPU while idle;
            off whenever a real-time loop shares the cores).
        inter_op_threads: threads across independent nodes (only with ``execution_mode``
            ``parallel``).
        execution_mode: ``sequential`` | ``parallel``.
        optimization: graph optimisation level ``disable`` | ``basic`` | ``extended`` | ``all``.
        thread_affinity: CPU ids (0-based, as ``os.sched_setaffinity``) for the intra-op
            pool threads, one CPU each in turn; None/empty = onnxruntime's default. The
            calling thread keeps its own affinity.
        dims: free-dimension overrides by name (``{"height": 256, "width": 320}``): symbolic
            dimensions fixed before optimisation; the buffers take the same sizes.
        graph_cache: folder of saved optimised graphs (``rt.perception.ort_graph_cache``);
            None = optimise at every creation.
        dynamic_block_base: onnxruntime ``session.dynamic_block_base`` (0 = off): smaller,
            dynamically claimed work blocks, which helps when one intra-op thread shares
            its core with another busy thread.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        threads: int = 2,
        warmup: int = 1,
        input_shapes: Mapping[str, Sequence[int]] | None = None,
        spinning: bool = False,
        *,
        inter_op_threads: int = 1,
        execution_mode: str = "sequential",
        optimization: str = "all",
        thread_affinity: Sequence[int] | None = None,
        dims: Mapping[str, int] | None = None,
        graph_cache: str | os.PathLike[str] | None = None,
        dynamic_block_base: int = 0,
    ) -> None:
        if threads < 1:
            raise ModelError(f"threads must be >= 1, got {threads}")
        if inter_op_threads < 1:
            raise ModelError(f"inter_op_threads must be >= 1, got {inter_op_threads}")
        if optimization not in OPTIMIZATION_LEVELS:
            raise ModelError(f"optimization must be one of {', '.join(OPTIMIZATION_LEVELS)}, got {optimization!r}")
        if execution_mode not in EXECUTION_MODES:
            raise ModelError(f"execution_mode must be one of {', '.join(EXECUTION_MODES)}, got {execution_mode!r}")
        self.path = _resolve(path)
        self.threads = int(threads)
        self.spinning = bool(spinning)
        self.optimization = optimization
        self.dims = {str(k): int(v) for k, v in (dims or {}).items()}
        for k, v in self.dims.items():
            if v < 1:
                raise ModelError(f"{self.path}: dimension {k!r} must be >= 1, got {v}")
        affinity = affinity_string(thread_affinity or [], self.threads)

        def options(level: str) -> ort.SessionOptions:
            opts = ort.SessionOptions()
            opts.intra_op_num_threads = self.threads
            opts.inter_op_num_threads = int(inter_op_threads)
            opts.execution_mode = EXECUTION_MODES[execution_mode]
            opts.graph_optimization_level = OPTIMIZATION_LEVELS[level]
            opts.log_severity_level = 3
            spin = "1" if spinning else "0"
            opts.add_session_config_entry("session.intra_op.allow_spinning", spin)
            opts.add_session_config_entry("session.inter_op.allow_spinning", spin)
            if affinity:
                opts.add_session_config_entry("session.intra_op_thread_affinities", affinity)
            if dynamic_block_base > 0:
                opts.add_session_config_entry("session.dynamic_block_base", str(int(dynamic_block_base)))
            for name, value in self.dims.items():
                opts.add_free_dimension_override_by_name(name, value)
            return opts

        # graph_source: "model" (optimised now), "saved" (optimised now and written to the
        # cache), "cache" (an optimised graph loaded from the cache)
        self.graph_source = "model"
        self.cached_graph: Path | None = None
        self.session = self._open(options, graph_cache)

        shapes = dict(input_shapes or {})
        self.inputs: dict[str, np.ndarray] = {}
        for meta in self.session.get_inputs():
            shape = self._fixed_shape(meta.name, meta.shape, shapes.get(meta.name))
            self.inputs[meta.name] = np.zeros(shape, dtype=_dtype(meta.type, self.path, meta.name))
        unknown = set(shapes) - set(self.inputs)
        if unknown:
            raise ModelError(
                f"{self.path}: input_shapes names unknown inputs {sorted(unknown)} "
                f"(inputs: {list(self.inputs)})"
            )
        self.input_names = list(self.inputs)
        self.input = self.inputs[self.input_names[0]]
        self.input_shape = tuple(self.input.shape)
        self.output_names = [o.name for o in self.session.get_outputs()]

        # Output shapes can be symbolic in the model: one plain run tells the real ones.
        try:
            probe = self.session.run(self.output_names, self.inputs)
        except Exception as exc:
            raise ModelError(f"{self.path}: first run failed: {exc}") from None
        self.outputs: dict[str, np.ndarray] = {
            name: np.empty_like(np.ascontiguousarray(value))
            for name, value in zip(self.output_names, probe, strict=True)
        }

        self.run_options = ort.RunOptions()
        self.binding = self.session.io_binding()
        for name, buf in self.inputs.items():
            self.binding.bind_cpu_input(name, buf)
        for name, buf in self.outputs.items():
            self.binding.bind_output(
                name,
                device_type="cpu",
                device_id=0,
                element_type=buf.dtype.type,
                shape=buf.shape,
                buffer_ptr=buf.ctypes.data,
            )
        for _ in range(max(0, int(warmup))):
            self.run()

    def _create(self, model: Path, opts: ort.SessionOptions) -> ort.InferenceSession:
        try:
            return ort.InferenceSession(str(model), sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ModelError(f"{model}: onnxruntime cannot load the model: {exc}") from None

    def _open(
        self, options: Callable[[str], ort.SessionOptions], graph_cache: str | os.PathLike[str] | None
    ) -> ort.InferenceSession:
        """A session on the model, through the optimised-graph cache when one is given."""
        if graph_cache is None or os.fspath(graph_cache) == "" or self.optimization == "disable":
            return self._create(self.path, options(self.optimization))
        from rt.perception.ort_graph_cache import cached_graph_path

        folder = Path(graph_cache)
        target = cached_graph_path(folder, self.path, self.optimization, self.dims)
        self.cached_graph = target
        if target.is_file():
            try:
                session = self._create(target, options("disable"))  # already optimised
                self.graph_source = "cache"
                return session
            except ModelError:
                target.unlink(missing_ok=True)  # unreadable or stale: rebuild it below
        opts = options(self.optimization)
        tmp = target.with_name(f"{target.stem}.{os.getpid()}.{threading.get_ident()}.tmp")
        try:
            folder.mkdir(parents=True, exist_ok=True)
            opts.optimized_model_filepath = str(tmp)
        except OSError:
            return self._create(self.path, opts)  # no writable cache: optimise every time
        session = self._create(self.path, opts)
        try:
            os.replace(tmp, target)
            self.graph_source = "saved"
        except OSError:
            tmp.unlink(missing_ok=True)
            return session
        from rt.perception.ort_graph_cache import prune

        prune(folder, self.path, target)
        return session

    def _fixed_shape(
        self, name: str, model_shape: Sequence[int | str | None], given: Sequence[int] | None
    ) -> tuple[int, ...]:
        if given is not None:
            shape = tuple(int(d) for d in given)
            if len(shape) != len(model_shape) or any(
                isinstance(m, int) and m != g for m, g in zip(model_shape, shape, strict=True)
            ):
                raise ModelError(
                    f"{self.path}: input {name!r} shape {list(shape)} does not fit the model's "
                    f"{list(model_shape)}"
                )
            return shape
        out: list[int] = []
        for axis, d in enumerate(model_shape):
            if isinstance(d, int) and d > 0:
                out.append(d)
            elif isinstance(d, str) and d in self.dims:
                out.append(self.dims[d])
            elif axis == 0:
                out.append(1)  # symbolic batch dimension -> 1
            else:
                raise ModelError(
                    f"{self.path}: input {name!r} has a symbolic dimension {d!r} at axis {axis} "
                    f"(model shape {list(model_shape)}); pass input_shapes={{{name!r}: [...]}} or dims={{{d!r}: N}}"
                )
        return tuple(out)

    def run(self) -> dict[str, np.ndarray]:
        """Run on the current input buffers; returns the (reused) output buffers by name."""
        self.session.run_with_iobinding(self.binding, self.run_options)
        return self.outputs

    def __repr__(self) -> str:
        ins = {k: list(v.shape) for k, v in self.inputs.items()}
        outs = {k: list(v.shape) for k, v in self.outputs.items()}
        return f"OnnxSession({self.path.name}, threads={self.threads}, inputs={ins}, outputs={outs})"

    def describe(self) -> dict[str, object]:
        """The settings this session runs with (for benchmark tables and reports)."""
        return {
            "model": self.path.name, "threads": self.threads, "spinning": self.spinning,
            "optimization": self.optimization, "dims": dict(self.dims), "graph_source": self.graph_source,
            "input_shape": list(self.input_shape),
        }
