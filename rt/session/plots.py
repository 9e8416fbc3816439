"""A session's PNG plots (matplotlib, Agg backend), written beside ``report.json``:

- ``angles.png``: actual (read back over the bus) vs target F(D) angles over DoC (%), one
  panel per DOF, one line pair per trial;
- ``latency.png``: histogram of frame times (deadline -> end of the last stage) and of
  frame-to-command latency (capture -> command written), budget marked; on a simulated
  clock (``--fast``) one histogram, the host's compute time per frame;
- ``intent.png``: intent timeline per trial: the running estimate over time, the commit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DOF_LABELS = ("pinky", "ring", "middle", "index", "thumb bend", "thumb rotation")


@dataclass
class TrialTrace:
    """What a trial's plots need (degrees at this edge)."""

    label: str
    doc_pct: np.ndarray = field(default_factory=lambda: np.zeros(0))  # [N]
    target_deg: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))  # [N, 6]
    actual_deg: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))  # [N, 6]
    intent_t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))  # [M]
    intent_running: list[str | None] = field(default_factory=list)  # [M]
    committed_t_s: float | None = None
    committed: str | None = None
    intended: str | None = None


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_angles(traces: list[TrialTrace], path: str | Path) -> Path:
    plt = _plt()
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, ax in enumerate(axes.flat):
        for i, tr in enumerate(traces):
            if tr.doc_pct.size == 0:
                continue
            c = colors[i % len(colors)]
            ax.plot(tr.doc_pct, tr.target_deg[:, j], "--", color=c, lw=1.0, label=f"{tr.label} F(D)" if j == 0 else None)
            ax.plot(tr.doc_pct, tr.actual_deg[:, j], "-", color=c, lw=1.4, label=f"{tr.label} actual" if j == 0 else None)
        ax.set_title(DOF_LABELS[j])
        ax.set_ylabel("angle (deg)")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("DoC (%)")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="lower center", ncol=min(6, len(handles)), fontsize=7)
    fig.suptitle("Hand angles read back over the bus (solid) vs target F(D) (dashed)")
    fig.tight_layout(rect=(0, 0.06, 1, 0.96))
    p = Path(path)
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return p


def plot_latency(frame_ms: np.ndarray, f2c_ms: np.ndarray | None, budget_ms: float, path: str | Path,
                 title: str = "") -> Path:
    """Histograms of frame time and frame-to-command latency; ``f2c_ms`` None (a simulated
    clock has none): one panel, ``frame_ms`` labelled as the host's compute time per frame."""
    plt = _plt()
    panels = [(frame_ms, "frame time (deadline -> last stage done)")]
    if f2c_ms is None:
        panels = [(frame_ms, "host compute time per frame (perf_counter)")]
    else:
        panels.append((f2c_ms, "frame-to-command (capture -> written to bus)"))
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4), squeeze=False)
    for ax, (data, name) in zip(axes[0], panels, strict=True):
        data = np.asarray(data, dtype=np.float64)
        if data.size:
            hi = max(float(np.percentile(data, 99.9)) * 1.2, budget_ms * 1.1)
            ax.hist(np.clip(data, 0, hi), bins=80, range=(0, hi), color="tab:blue")
            p50, p99 = np.percentile(data, [50, 99])
            ax.axvline(p50, color="tab:green", ls=":", label=f"p50 {p50:.2f} ms")
            ax.axvline(p99, color="tab:orange", ls=":", label=f"p99 {p99:.2f} ms")
        ax.axvline(budget_ms, color="tab:red", ls="--", label=f"budget {budget_ms:.1f} ms")
        ax.set_yscale("log")
        ax.set_xlabel("ms")
        ax.set_ylabel("frames")
        ax.set_title(name, fontsize=10)
        ax.legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return p


def plot_intent(traces: list[TrialTrace], path: str | Path) -> Path:
    plt = _plt()
    names = sorted({n for tr in traces for n in tr.intent_running if n} | {tr.intended for tr in traces if tr.intended})
    index = {n: i for i, n in enumerate(names)}
    fig, ax = plt.subplots(figsize=(11, 0.6 * max(3, len(traces)) + 1.5))
    cmap = plt.get_cmap("tab10")
    for row, tr in enumerate(traces):
        t = np.asarray(tr.intent_t_s, dtype=np.float64)
        for k in range(len(t)):
            name = tr.intent_running[k]
            if name is None:
                continue
            t1 = t[k + 1] if k + 1 < len(t) else t[k] + (t[1] - t[0] if len(t) > 1 else 0.033)
            ax.barh(row, t1 - t[k], left=t[k], height=0.6, color=cmap(index[name] % 10), lw=0)
        if tr.committed_t_s is not None:
            ok = tr.committed == tr.intended
            ax.plot([tr.committed_t_s], [row], marker="v", ms=10, color="k" if ok else "tab:red")
    ax.set_yticks(range(len(traces)))
    ax.set_yticklabels([f"{tr.label} ({tr.intended})" for tr in traces], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("time in trial (s)")
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Patch(color=cmap(i % 10), label=n) for n, i in index.items()]
    handles += [Line2D([], [], marker="v", ls="", color="k", label="commit (correct)"),
                Line2D([], [], marker="v", ls="", color="tab:red", label="commit (wrong)")]
    ax.legend(handles=handles, fontsize=7, loc="upper right", ncol=2)
    ax.set_title("Running intent estimate (MTR-GIE) and commit per trial")
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=90)
    plt.close(fig)
    return p
