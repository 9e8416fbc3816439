"""``prosthand library build | show | eval``: gesture libraries from demonstrations (SG-GM)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from rt.errors import InputError
from rt.gesture.build import build_entries, score_demonstration
from rt.gesture.demo_io import load_demonstration
from rt.gesture.library import GestureLibrary, LibraryEntry, default_library_path
from rt.gesture.sggm import DOF_NAMES

BUILD_DOC = """\
Fit SG-GM gesture functions (4th-order polynomials F_j(D), paper eq. 3) to demonstration
files (JSONL, docs/gesture-library.md) and write a gesture library JSON. Demonstrations of
the same class with sizes within 15 % are pooled into one entry (--separate: one entry
each); demonstrations of the other hand than --hand are mirrored. --recording PATH
turns an RGB-D recording (a folder, an MCAP file of `record --out FILE.mcap` or
`run --record`, or a .bag) into a demonstration first (hand pipeline + object detector,
rules in docs/gesture-library.md). The library is written
atomically; an existing OUT is refused unless --append (its entries are kept and the new
ones added) or --force (replaced). With --json prints {"out": path, "kept": n,
"entries": [{"class", "size_m", "hand", "demos", "frames", "frames_rejected",
"fit_r2" [6], "fit_rmse_deg" [6], "d_range_m"}]}."""

SHOW_DOC = """\
Print the entries of a gesture library (LIB omitted: the shipped default library). With
--json prints {"source", "format", "version", "entries": [{"index", "class", "size_m",
"hand", "d_range_m", "d_start_m", "d_end_m", "coefficients_deg" [6][5] (ascending powers
of D in metres, degrees), "fit", "provenance", "cloud_points"}]}. --plot OUT.png draws
F_j against the degree of completion DoC (eq. 16) per DOF for every entry."""

EVAL_DOC = """\
Score a library's gesture function against a demonstration's angles: the entry is looked
up by the demonstration's class, size (and reference cloud if any); F(D) is evaluated at
the raw distances of the demonstration's grasping segment (same segment and Hampel
outlier rules as build; --no-reject keeps every segment frame) and compared with the
demonstration's angles: standard R^2 and RMSE per DOF and their means (paper eq. 10-13,
corrected). With --json prints {"class", "r2", "rmse_deg", "per_dof": [{"dof", "r2",
"rmse_deg"} x6], "entry_class", "default_used", "frames", "frames_rejected",
"segment": {"start_s", "end_s", "duration_s", "d_start_m", "d_end_m"}, "fitness",
"warning"}."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("library", help="build, inspect and score gesture libraries (SG-GM)")
    lsub = p.add_subparsers(dest="library_command", metavar="ACTION", required=True)

    b = lsub.add_parser("build", help="fit demonstrations into a gesture library", description=BUILD_DOC)
    b.add_argument("--demo", action="append", default=[], metavar="FILE", help="demonstration JSONL (repeatable)")
    b.add_argument(
        "--recording", action="append", default=[], metavar="PATH",
        help="RGB-D recording of a human grasp (folder, FILE.mcap or .bag), run through the hand pipeline and "
        "detector (repeatable)",
    )
    b.add_argument("--class", dest="class_name", metavar="NAME", help="object class of the --recording grasps (default: the detected object nearest the wrist)")
    b.add_argument("--config", metavar="FILE", help="config TOML for the detector of --recording ([models] section)")
    b.add_argument("--save-demos", metavar="DIR", help="also write each --recording as a demonstration JSONL here")
    b.add_argument("--out", required=True, metavar="LIB.json", help="library file to write")
    b.add_argument("--append", action="store_true", help="keep the entries of an existing OUT and add the new ones")
    b.add_argument("--force", action="store_true", help="replace an existing OUT")
    b.add_argument("--hand", choices=("right", "left"), default="right", help="prosthesis side the entries are for")
    b.add_argument("--separate", action="store_true", help="one entry per demonstration (no pooling)")
    b.add_argument("--json", action="store_true", help="print the summary as JSON")
    b.set_defaults(func=_build)

    s = lsub.add_parser("show", help="list a library's entries, optionally plot F against DoC", description=SHOW_DOC)
    s.add_argument("library", nargs="?", metavar="LIB.json", help="library file (default: the shipped library)")
    s.add_argument("--json", action="store_true", help="print the entries as JSON")
    s.add_argument("--plot", metavar="OUT.png", help="write a PNG of F_j against DoC per DOF")
    s.set_defaults(func=_show)

    e = lsub.add_parser("eval", help="score a library's F against a demonstration (R^2, RMSE)", description=EVAL_DOC)
    e.add_argument("library", nargs="?", metavar="LIB.json", help="library file (default: the shipped library)")
    e.add_argument("--demo", required=True, metavar="FILE", help="demonstration JSONL")
    e.add_argument("--no-reject", action="store_true", help="score every frame of the segment (no Hampel rejection)")
    e.add_argument("--json", action="store_true", help="print the result as JSON")
    e.add_argument("--plot", metavar="OUT.png", help="write a PNG of the demonstration's angles and F against DoC")
    e.set_defaults(func=_eval)


def _lib_path(arg: str | None) -> Path:
    return default_library_path() if arg is None else Path(arg)


# --------------------------------------------------------------------------- build


def _build(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if not args.demo and not args.recording:
        raise InputError("library build: give at least one --demo FILE or --recording DIR")
    if args.append and args.force:
        raise InputError("library build: --append and --force exclude each other")
    kept: list[LibraryEntry] = []
    if out.exists():
        if args.append:
            kept = GestureLibrary.load(out).entries
        elif not args.force:
            raise InputError(f"{out}: exists; use --append to add entries or --force to replace it")
    elif args.append:
        raise InputError(f"{out}: --append given but the library does not exist")
    demos = [load_demonstration(p) for p in args.demo]
    demos += _recordings(args)
    new = build_entries(demos, target_hand=args.hand, separate=args.separate)
    lib = GestureLibrary(kept + new)
    lib.save(out)
    summary = {
        "out": str(out),
        "kept": len(kept),
        "entries": [
            {
                "class": e.class_name,
                "size_m": [float(v) for v in e.size_m],
                "hand": e.hand,
                "demos": len(e.provenance.get("demos", [])),
                "frames": e.fit.get("frames"),
                "frames_rejected": e.fit.get("frames_rejected"),
                "fit_r2": e.fit.get("r2"),
                "fit_rmse_deg": e.fit.get("rmse_deg"),
                "d_range_m": [e.function.d_min, e.function.d_max],
            }
            for e in new
        ],
    }
    if args.json:
        print(json.dumps(summary))
    else:
        for e in summary["entries"]:
            r2 = float(np.mean(e["fit_r2"]))
            rm = float(np.mean(e["fit_rmse_deg"]))
            print(
                f"{e['class']:<12} {e['hand']:<5} demos={e['demos']} frames={e['frames']} "
                f"rejected={e['frames_rejected']} D=[{e['d_range_m'][0]:.3f}, {e['d_range_m'][1]:.3f}] m "
                f"fit R2={r2:.4f} RMSE={rm:.2f} deg"
            )
        print(f"wrote {out} ({len(lib.entries)} entries, {len(kept)} kept)")
    return 0


def _recordings(args: argparse.Namespace) -> list[Any]:
    if not args.recording:
        return []
    from rt.camera.open import open_recording
    from rt.config import load_config
    from rt.gesture.demo_io import save_demonstration
    from rt.gesture.recording import demonstration_from_recording
    from rt.perception.detector import Detector
    from rt.perception.hand_pipeline import HandPipeline

    models = load_config(args.config).models
    detector = Detector.from_config(models)
    out = []
    for folder in args.recording:
        pipeline = HandPipeline(threads=models.threads)
        demo = demonstration_from_recording(folder, pipeline, detector, class_name=args.class_name,
                                            source_factory=open_recording)
        if args.save_demos:
            src = Path(folder)
            target = Path(args.save_demos) / f"{src.stem if src.is_file() else src.name}.jsonl"
            save_demonstration(demo, target)
            demo.source = str(target)
        out.append(demo)
    return out


# --------------------------------------------------------------------------- show


def _entry_json(i: int, e: LibraryEntry) -> dict[str, Any]:
    d = e.to_json()
    d.pop("cloud_m", None)
    return {"index": i, **d, "cloud_points": 0 if e.cloud_m is None else int(e.cloud_m.shape[0])}


def _show(args: argparse.Namespace) -> int:
    path = _lib_path(args.library)
    lib = GestureLibrary.load(path)
    if args.json:
        print(
            json.dumps(
                {
                    "source": str(path),
                    "format": "prosthand-gesture-library",
                    "version": 1,
                    "entries": [_entry_json(i, e) for i, e in enumerate(lib.entries)],
                }
            )
        )
    else:
        print(f"{path}: {len(lib.entries)} entries")
        for i, e in enumerate(lib.entries):
            size = " x ".join(f"{v:.3f}" for v in e.size_m)
            synth = " SYNTHETIC" if e.provenance.get("synthetic") else ""
            r2 = e.fit.get("r2")
            fit = f" fit R2={np.mean(r2):.4f}" if r2 else ""
            print(
                f"[{i}] {e.class_name:<12} {e.hand:<5} size {size} m  D=[{e.function.d_min:.3f}, "
                f"{e.function.d_max:.3f}] m{fit}{synth}"
            )
    if args.plot:
        plot_library(lib, Path(args.plot))
        if not args.json:
            print(f"wrote {args.plot}")
    return 0


def _figure_6dof(title: str) -> tuple[Any, Any]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), sharex=True)
    fig.suptitle(title)
    for j, ax in enumerate(axes.flat):
        ax.set_title(DOF_NAMES[j])
        ax.set_xlim(0, 100)
        ax.grid(alpha=0.3)
        if j >= 3:
            ax.set_xlabel("DoC (%)")
        if j % 3 == 0:
            ax.set_ylabel("angle (deg)")
    return fig, axes


def _save(fig: Any, out: Path) -> None:
    import matplotlib.pyplot as plt

    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=100, format="png")
    plt.close(fig)


def plot_library(lib: GestureLibrary, out: Path) -> None:
    """PNG of F_j(D) against DoC (0 % at D_start, 100 % at D_end) for every entry."""
    fig, axes = _figure_6dof(f"gesture library: {lib.source or 'in memory'}")
    for e in lib.entries:
        doc = np.linspace(0.0, 1.0, 101)
        d = e.d_start - doc * (e.d_start - e.d_end)
        a = np.degrees(e.function.evaluate_many(d))
        for j, ax in enumerate(axes.flat):
            ax.plot(doc * 100, a[:, j], label=f"{e.class_name} ({e.hand})")
    axes.flat[0].legend(fontsize=7)
    _save(fig, out)


# --------------------------------------------------------------------------- eval


def _eval(args: argparse.Namespace) -> int:
    lib = GestureLibrary.load(_lib_path(args.library))
    demo = load_demonstration(args.demo)
    result = score_demonstration(lib, demo, reject_outliers=not args.no_reject)
    if args.json:
        print(json.dumps(result))
    else:
        if result["warning"]:
            print(f"warning: {result['warning']}")
        print(f"{result['class']}: R2 = {result['r2']:.4f}, RMSE = {result['rmse_deg']:.2f} deg "
              f"({result['frames']} frames, {result['frames_rejected']} rejected)")
        for d in result["per_dof"]:
            print(f"  {d['dof']:<15} R2 = {d['r2']:.4f}  RMSE = {d['rmse_deg']:.2f} deg")
    if args.plot:
        _plot_eval(lib, demo, result, Path(args.plot))
    return 0


def _plot_eval(lib: GestureLibrary, demo: Any, result: dict[str, Any], out: Path) -> None:
    from rt.gesture.sggm import degree_of_completion, segment_demonstration

    seg = segment_demonstration(demo)
    entry = lib.lookup(demo.class_name, size_m=demo.size_m, cloud=demo.cloud_m, hand=demo.hand).entry
    doc = np.asarray(degree_of_completion(seg.d, seg.d_start, seg.d_end)) * 100
    pred = np.degrees(entry.function.evaluate_many(seg.d))
    obs = np.degrees(seg.alpha)
    fig, axes = _figure_6dof(f"{Path(demo.source).name}: R2 = {result['r2']:.3f}, RMSE = {result['rmse_deg']:.2f} deg")
    order = np.argsort(doc)
    for j, ax in enumerate(axes.flat):
        ax.plot(doc, obs[:, j], ".", ms=3, label="demonstration")
        ax.plot(doc[order], pred[order, j], "-", label=f"F ({entry.class_name})")
        ax.set_xlim(min(0.0, float(doc.min())), max(100.0, float(doc.max())))
    axes.flat[0].legend(fontsize=7)
    _save(fig, out)
