"""The benchmark's figures (PNG, in the style of the paper's result figures) and its
Markdown table, ours beside the paper's, each number with its trial count."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rt.session.plots import DOF_LABELS, _plt

METHOD_LABELS = {"mtr-gie": "MTR-GIE (paper's method)", "head-vmc": "Head-VMC", "hand-vmc": "Hand-VMC"}


def _label(method: str, default: str) -> str:
    name = METHOD_LABELS.get(method, method)
    return f"{name}, default" if method == default else name


def plot_intent_accuracy(doc: dict[str, Any], path: Path) -> Path:
    from rt.bench.paper import SPACINGS

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    xs = [float(s) for s in SPACINGS]
    for m, per in doc["intent"].items():
        ys = [per[s]["accuracy"] for s in SPACINGS]
        n = per[SPACINGS[0]]["trials"]
        ax.plot(xs, [100 * y if y is not None else np.nan for y in ys], "-o",
                label=f"{_label(m, doc['default_method'])} (SIL, n={n}/spacing)")
    paper = doc["paper"]["intent"]
    ax.plot(xs, [100 * paper["mtr-gie"][s]["accuracy"] for s in SPACINGS], "k--s", mfc="none",
            label="MTR-GIE, paper (real)")
    for m, style in (("head-vmc", ":"), ("hand-vmc", "-.")):
        ax.axhline(100 * paper[m]["mean"]["accuracy"], color="grey", ls=style, lw=1,
                   label=f"{METHOD_LABELS[m]}, paper mean (real)")
    ax.set_xlabel("object spacing (m)")
    ax.set_ylabel("intent accuracy (%)")
    ax.invert_xaxis()
    ax.set_ylim(0, 102)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title("Intent accuracy against object spacing (ours: SIMULATED closed loop)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_angle_traces(traces: list[dict[str, Any]], path: Path) -> Path:
    """One SG-GM single-object trial per object: the hand's angles (solid) against F(D) (dashed)."""
    plt = _plt()
    per: dict[str, dict[str, Any]] = {}
    for t in traces:
        if t["intended"] not in per or (t["success"] and not per[t["intended"]]["success"]):
            per[t["intended"]] = t
    names = sorted(per)
    cols = 4
    rows = max(1, -(-len(names) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.2 * rows), squeeze=False, sharey=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax in axes.flat[len(names):]:
        ax.axis("off")
    for ax, name in zip(axes.flat, names, strict=False):
        t = per[name]
        doc = np.asarray(t["doc_pct"])
        tgt = np.asarray(t["target_deg"])
        act = np.asarray(t["actual_deg"])
        for j in range(6):
            ax.plot(doc, tgt[:, j], "--", color=colors[j], lw=1)
            ax.plot(doc, act[:, j], "-", color=colors[j], lw=1.4, label=DOF_LABELS[j])
        r2 = "-" if t["r2"] is None else f"{t['r2']:.2f}"
        ax.set_title(f"{name}: R² {r2}", fontsize=9)
        ax.set_xlabel("DoC (%)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("angle (deg)")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=6, fontsize=8)
    fig.suptitle("SG-GM, one SIL trial per object: hand angles read back (solid) vs F(D) (dashed); SIMULATED",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 0.95))
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_grasp_bars(doc: dict[str, Any], path: Path) -> Path:
    plt = _plt()
    g = doc["grasp"]
    p = doc["paper"]["grasp"]
    bars = [("SG-GM single", g["sggm"]["single"]), ("SG-GM multi", g["sggm"]["multi"]),
            ("Static-MC single", g["static-mc"]["single"]), ("Static-MC multi", g["static-mc"]["multi"])]
    paper = {"r2_mean": p["sggm"]["single"]["r2_mean"], "rmse_deg_mean": p["sggm"]["single"]["rmse_deg_mean"],
             "success_rate": p["sggm"]["single"]["success_rate"], "duration_s_mean": p["sggm"]["single"]["duration_s_mean"]}
    static_paper = {"rmse_deg_mean": p["static-mc"]["single"]["rmse_deg_mean"],
                    "duration_s_mean": p["static-mc"]["single"]["duration_s_mean"]}
    fig, axes = plt.subplots(1, 4, figsize=(15, 4))
    for ax, (key, title) in zip(axes, (("r2_median", "R² (median; paper: mean)"), ("rmse_deg_mean", "RMSE (deg)"),
                                       ("success_rate", "success rate"), ("duration_s_mean", "duration (s)")),
                                strict=True):
        vals = [b[1][key] if b[1][key] is not None else np.nan for b in bars]
        x = np.arange(len(bars))
        ax.bar(x, vals, color=["tab:blue", "tab:cyan", "tab:orange", "tab:red"])
        pk = "r2_mean" if key == "r2_median" else key
        ax.axhline(paper[pk], color="k", ls="--", lw=1, label="SG-GM, paper (real)")
        if pk in static_paper:
            ax.axhline(static_paper[pk], color="tab:red", ls=":", lw=1, label="Static-MC, paper (real)")
        ax.set_xticks(x, [f"{b[0]}\n(n={b[1]['trials']})" for b in bars], fontsize=7)
        ax.set_title(title, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
        if key == "r2_median":
            ax.axhline(0, color="grey", lw=0.8)
        ax.legend(fontsize=7)
    fig.suptitle("SG-GM against Static-MC (ours: SIMULATED closed loop)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write_figures(doc: dict[str, Any], traces: list[dict[str, Any]], out: Path) -> list[Path]:
    files = [plot_intent_accuracy(doc, out / "intent_accuracy.png"), plot_grasp_bars(doc, out / "grasp.png")]
    if traces:
        files.append(plot_angle_traces(traces, out / "angles_per_object.png"))
    return files


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def _num(x: Any, fmt: str = "{:.3f}") -> str:
    if x is None:
        return "-"
    return fmt.format(x) if isinstance(x, (int, float)) else str(x)


def write_markdown(doc: dict[str, Any], path: Path) -> Path:
    from rt.bench.paper import SPACINGS

    lines = [
        "# prosthand bench paper",
        "",
        f"Ours: **SIMULATED** (SIL closed loop, seed {doc['seed']}, {doc['trials_per_condition']} trials per "
        f"condition); the paper: real subjects and a real RH56 hand. Default estimator: `{doc['default_method']}`. "
        f"Wall {doc['wall_s']} s for {doc['sim_s']} simulated s (x{doc['realtime_factor']} real time, "
        f"{doc['jobs']} jobs, {doc['host']['cpu_model']}).",
        "",
        "## Intent accuracy against object spacing",
        "",
        "| method | " + " | ".join(f"{s} m" for s in SPACINGS) + " | mean | DoC at decision |",
        "|---|" + "---|" * (len(SPACINGS) + 2),
    ]
    for m, per in doc["intent"].items():
        cells = [f"{_pct(per[s]['accuracy'])} (n={per[s]['trials']})" for s in SPACINGS]
        lines.append(f"| {_label(m, doc['default_method'])} | " + " | ".join(cells)
                     + f" | {_pct(per['mean']['accuracy'])} (n={per['mean']['trials']}) | "
                     f"{_num(per['mean']['decision_doc_mean'], '{:.2f}')} |")
    pi = doc["paper"]["intent"]
    lines.append("| MTR-GIE, paper | " + " | ".join(_pct(pi["mtr-gie"][s]["accuracy"]) for s in SPACINGS)
                 + f" | {_pct(pi['mtr-gie']['mean']['accuracy'])} | - |")
    for m in ("head-vmc", "hand-vmc"):
        lines.append(f"| {METHOD_LABELS[m]}, paper | " + " | ".join("-" for _ in SPACINGS)
                     + f" | {_pct(pi[m]['mean']['accuracy'])} | - |")
    lines += ["", "## Grasps", "",
              "| controller | layout | trials | success | R² median | R² mean | R² eq. 10 mean | RMSE (deg) | "
              "duration (s) | after the wrist stopped (s) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for ctrl, per in doc["grasp"].items():
        for layout, g in per.items():
            dur = "-" if g["duration_s_mean"] is None else f"{g['duration_s_mean']:.2f} ± {_num(g['duration_s_std'], '{:.2f}')}"
            lines.append(f"| {ctrl} | {layout} | {g['trials']} | {_pct(g['success_rate'])} | {_num(g['r2_median'])} | "
                         f"{_num(g['r2_mean'])} | {_num(g.get('r2_eq10_mean'))} | {_num(g['rmse_deg_mean'], '{:.2f}')} | {dur} | "
                         f"{_num(g['after_reach_s_mean'], '{:.2f}')} |")
    pg = doc["paper"]["grasp"]
    s1 = pg["sggm"]["single"]
    # the paper's R² is its eq. 10 (the spread of F as the denominator): that column
    lines.append(f"| SG-GM, paper | single | - | {_pct(s1['success_rate'])} | - | - | {s1['r2_mean']} | "
                 f"{s1['rmse_deg_mean']} | {s1['duration_s_mean']} ± {s1['duration_s_std']} | - |")
    lines.append(f"| SG-GM, paper | multi | - | {_pct(pg['sggm']['multi']['success_rate'])} | - | - | - | - | - | - |")
    sm = pg["static-mc"]["single"]
    lines.append(f"| Static-MC, paper | single | - | - | - | - | {sm['r2_mean']} | {sm['rmse_deg_mean']} | "
                 f"{sm['duration_s_mean']} | - |")
    lines += ["", "Notes:", ""] + [f"- {n}" for n in doc["notes"]] + [""]
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
