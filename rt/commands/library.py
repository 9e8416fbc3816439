"""``prosthand library build | show | eval``: gesture libraries from demonstrations (SG-GM)."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from rt.errors import InputError
from rt.gesture.build import DEFAULT_METHOD, METHODS, build_entries, score_demonstration
from rt.gesture.demo_io import load_class_list, load_demonstration
from rt.gesture.grab import demo_files, load_grab_folder
from rt.gesture.library import GestureLibrary, LibraryEntry, default_library_path
from rt.gesture.pooling import ALIGNS, DEFAULT_POOL, PoolRules
from rt.gesture.sggm import DOF_NAMES

BUILD_DOC = """\
Build a gesture library JSON from demonstration files (JSONL, docs/gesture-library.md).
Demonstrations of the same class with sizes within 15 % make one entry (--separate: one
entry each); demonstrations of the other hand than --hand are mirrored. --method pooled
(default): per-demonstration curves aligned in DoC, a demonstration that disagrees with
the rest rejected, the mean shrunk toward the build's other entries (a prior, when the
build has >= 3 other entries; those closing alike weigh most), F(D) a 4th-order
polynomial of D, and the spread of the
demonstrations stored per DOF. --method paper: the paper's least-squares 4th-order fit
F_j(D) (eq. 3) to the segment frames (pooled frames when several). --demo-dir DIR takes
every *.jsonl in DIR; --grab DIR a GRAB-format folder (demos/*.jsonl with joints/*.npy:
wrist and angles recomputed from the 21 joints by the project's alpha_from_keypoints).
--recording PATH turns an RGB-D recording (a folder, an MCAP file of `record --out
FILE.mcap` or `run --record`, or a .bag) into a demonstration first (hand pipeline +
object detector). --classes FILE (one class per line) refuses a
demonstration of a class not in it. The library is written atomically; an existing OUT
is refused unless --append (its entries are kept and the new ones added) or --force
(replaced). With --json prints {"out": path, "kept": n, "entries": [{"class", "size_m",
"hand", "method", "demos", "demos_used", "rejected": [{"file", "reason"}], "frames",
"frames_rejected", "fit_r2" [6], "fit_rmse_deg" [6], "spread_rms_deg" [6] or null,
"d_range_m"}]}."""

SHOW_DOC = """\
Print the entries of a gesture library (LIB omitted: the shipped default library): class,
hand, size, D range, fit, method, demonstrations used, and the stored spread (per DOF,
RMS over D of the expected deviation of a new demonstration from F; "-" when the entry
has none: paper method or version 1 file). With --json prints {"source", "format",
"version", "entries": [{"index", "class", "size_m", "hand", "d_range_m", "d_start_m",
"d_end_m", "coefficients_deg" [6][5] (ascending powers of D in metres, degrees),
"spread" ({"d_m", "sd_deg", "takes", "source"} or absent), "spread_rms_deg" [6] or null,
"fit", "provenance", "cloud_points"}]}. --plot OUT.png draws F_j against the degree of
completion DoC (eq. 16) per DOF for every entry, with the spread as a band."""

EVAL_DOC = """\
Score a library's gesture function against a demonstration's angles: the entry is looked
up by the demonstration's class, size (and reference cloud if any); F(D) is evaluated at
the raw distances of the demonstration's grasping segment (same segment and Hampel
outlier rules as build; --no-reject keeps every segment frame) and compared with the
demonstration's angles: standard R^2 and RMSE per DOF and their means (paper eq. 10-13,
corrected). With --json prints {"class", "r2", "rmse_deg", "per_dof": [{"dof", "r2",
"rmse_deg"} x6], "entry_class", "default_used", "frames", "frames_rejected",
"segment": {"start_s", "end_s", "duration_s", "d_start_m", "d_end_m"}, "fitness",
"warning"}.

--loso (no LIB): leave-one-sequence-out over the given demonstrations (--demo, --demo-dir,
--grab): for every class with >= 2 sequences each sequence is held out, libraries are
built from all the other demonstrations, and the held-out one is scored as above (RMSE,
mean over the DOFs) for: mean_pose (the class's mean angles held constant), single_paper
(paper fit to one other sequence, averaged over them), pooled_paper (paper fit to all
other sequences), single (pooled method from one sequence), pooled (pooled method).
With --json prints {"methods", "objects": [{"class", "sequences", "rmse_deg": {method:
deg or null}, "failed": {method: n}, "spread": {"sd_rms_deg", "z_rms", "within_1sd"}}],
"median_rmse_deg": {method}, "mean_rmse_deg": {method}, "median_over_sequences_rmse_deg":
{method}, "builds": {method: {"total",
"failed"}}, "skipped": [classes with one sequence], "spread": {"median_z_rms",
"median_within_1sd", "median_sd_rms_deg"}}. Progress goes to stderr (--quiet: none)."""


def _add_sources(p: argparse.ArgumentParser) -> None:
    p.add_argument("--demo", action="append", default=[], metavar="FILE", help="demonstration JSONL (repeatable)")
    p.add_argument("--demo-dir", action="append", default=[], metavar="DIR",
                   help="every *.jsonl demonstration in DIR, sorted by name (repeatable)")
    p.add_argument("--grab", action="append", default=[], metavar="DIR",
                   help="GRAB-format folder: demos/*.jsonl with joints/*.npy, angles recomputed from the joints (repeatable)")
    p.add_argument("--classes", metavar="FILE", help="known class names, one per line: other classes are an error")


def _add_pool_rules(p: argparse.ArgumentParser) -> None:
    p.add_argument("--align", choices=ALIGNS, default=DEFAULT_POOL.align,
                   help="pooled method: phase alignment of the demonstrations (doc: DoC per demonstration; distance: none)")
    p.add_argument("--reject-factor", type=float, default=DEFAULT_POOL.reject_factor, metavar="X",
                   help="pooled method: reject a demonstration farther than X times the median from the others' mean "
                        "(needs >= 3; 0 = keep all)")
    p.add_argument("--prior-k", type=float, nargs=2, default=(DEFAULT_POOL.prior_k_start, DEFAULT_POOL.prior_k_hold),
                   metavar=("START", "HOLD"),
                   help="pooled method: prior pseudo-demonstrations at DoC 0 and DoC 1 (0 0 = no prior)")
    p.add_argument("--prior-bandwidth", type=float, default=DEFAULT_POOL.prior_bandwidth_deg or 0.0, metavar="DEG",
                   help="pooled method: the prior weighs the other entries by similarity, exp(-r^2 / 2 DEG^2), "
                        "r = RMS difference of their mean curves (0 = all entries equally)")


def _pool_rules(args: argparse.Namespace) -> PoolRules:
    reject = None if not args.reject_factor else float(args.reject_factor)
    if reject is not None and reject <= 1.0:
        raise InputError(f"--reject-factor: expected 0 (off) or a number > 1, got {args.reject_factor}")
    k0, k1 = (float(v) for v in args.prior_k)
    if k0 < 0 or k1 < 0:
        raise InputError(f"--prior-k: expected two numbers >= 0, got {k0} {k1}")
    if args.prior_bandwidth < 0:
        raise InputError(f"--prior-bandwidth: expected a number >= 0 (degrees), got {args.prior_bandwidth}")
    bandwidth = float(args.prior_bandwidth) if args.prior_bandwidth > 0 else None
    return replace(DEFAULT_POOL, align=args.align, reject_factor=reject, prior_k_start=k0, prior_k_hold=k1,
                   prior_bandwidth_deg=bandwidth)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("library", help="build, inspect and score gesture libraries (SG-GM)")
    lsub = p.add_subparsers(dest="library_command", metavar="ACTION", required=True)

    b = lsub.add_parser("build", help="fit demonstrations into a gesture library", description=BUILD_DOC)
    _add_sources(b)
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
    b.add_argument("--method", choices=METHODS, default=DEFAULT_METHOD,
                   help="pooled (default: aligned robust mean + spread) or paper (least-squares 4th-order F(D))")
    _add_pool_rules(b)
    b.add_argument("--json", action="store_true", help="print the summary as JSON")
    b.set_defaults(func=_build)

    s = lsub.add_parser("show", help="list a library's entries, optionally plot F against DoC", description=SHOW_DOC)
    s.add_argument("library", nargs="?", metavar="LIB.json", help="library file (default: the shipped library)")
    s.add_argument("--json", action="store_true", help="print the entries as JSON")
    s.add_argument("--plot", metavar="OUT.png", help="write a PNG of F_j against DoC per DOF")
    s.set_defaults(func=_show)

    e = lsub.add_parser("eval", help="score a library's F against a demonstration (R^2, RMSE), or LOSO over demonstrations",
                        description=EVAL_DOC)
    e.add_argument("library", nargs="?", metavar="LIB.json", help="library file (default: the shipped library)")
    _add_sources(e)
    e.add_argument("--loso", action="store_true", help="leave-one-sequence-out over the given demonstrations (no LIB)")
    _add_pool_rules(e)
    e.add_argument("--no-reject", action="store_true", help="score every frame of the segment (no Hampel rejection)")
    e.add_argument("--quiet", action="store_true", help="no progress on stderr (--loso)")
    e.add_argument("--json", action="store_true", help="print the result as JSON")
    e.add_argument("--plot", metavar="OUT.png", help="write a PNG of the demonstration's angles and F against DoC")
    e.set_defaults(func=_eval)


def _load_sources(args: argparse.Namespace) -> list[Any]:
    """Demonstrations of --demo, --demo-dir and --grab, in that order."""
    classes = load_class_list(args.classes) if args.classes else None
    files = [Path(f) for f in args.demo]
    for folder in args.demo_dir:
        files += demo_files(folder)
    demos = [load_demonstration(f, classes) for f in files]
    for folder in args.grab:
        for d in load_grab_folder(folder):
            if classes is not None:
                load_demonstration(d.extra["demo_file"], classes)  # the same class check, naming the JSONL
            demos.append(d)
    return demos


def _lib_path(arg: str | None) -> Path:
    return default_library_path() if arg is None else Path(arg)


# --------------------------------------------------------------------------- build


def _build(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if not (args.demo or args.demo_dir or args.grab or args.recording):
        raise InputError("library build: give at least one --demo FILE, --demo-dir DIR, --grab DIR or --recording DIR")
    if args.append and args.force:
        raise InputError("library build: --append and --force exclude each other")
    pool = _pool_rules(args)
    kept: list[LibraryEntry] = []
    if out.exists():
        if args.append:
            kept = GestureLibrary.load(out).entries
        elif not args.force:
            raise InputError(f"{out}: exists; use --append to add entries or --force to replace it")
    elif args.append:
        raise InputError(f"{out}: --append given but the library does not exist")
    demos = _load_sources(args)
    demos += _recordings(args)
    new = build_entries(demos, target_hand=args.hand, separate=args.separate, method=args.method, pool=pool)
    lib = GestureLibrary(kept + new)
    lib.save(out)
    summary = {"out": str(out), "kept": len(kept), "entries": [_build_summary(e) for e in new]}
    if args.json:
        print(json.dumps(summary))
    else:
        for e in summary["entries"]:
            r2 = float(np.mean(e["fit_r2"]))
            rm = float(np.mean(e["fit_rmse_deg"]))
            spread = "" if e["spread_rms_deg"] is None else f" spread={np.mean(e['spread_rms_deg']):.1f} deg"
            print(
                f"{e['class']:<14} {e['hand']:<5} {e['method']:<6} demos={e['demos_used']}/{e['demos']} "
                f"frames={e['frames']} rejected={e['frames_rejected']} D=[{e['d_range_m'][0]:.3f}, "
                f"{e['d_range_m'][1]:.3f}] m fit R2={r2:.4f} RMSE={rm:.2f} deg{spread}"
            )
            for r in e["rejected"]:
                print(f"  rejected {r['file']}: {r['reason']}")
        print(f"wrote {out} ({len(lib.entries)} entries, {len(kept)} kept)")
    return 0


def _build_summary(e: LibraryEntry) -> dict[str, Any]:
    demos = e.provenance.get("demos", [])
    return {
        "class": e.class_name,
        "size_m": [float(v) for v in e.size_m],
        "hand": e.hand,
        "method": e.fit.get("method", "paper"),
        "demos": len(demos),
        "demos_used": sum(1 for d in demos if d.get("used", True)),
        "rejected": [{"file": d["file"], "reason": d["rejected"]} for d in demos if "rejected" in d],
        "frames": e.fit.get("frames"),
        "frames_rejected": e.fit.get("frames_rejected"),
        "fit_r2": e.fit.get("r2"),
        "fit_rmse_deg": e.fit.get("rmse_deg"),
        "spread_rms_deg": _spread_rms(e),
        "d_range_m": [e.function.d_min, e.function.d_max],
    }


def _spread_rms(e: LibraryEntry) -> list[float] | None:
    return None if e.spread is None else [round(float(v), 3) for v in np.degrees(e.spread.rms_rad())]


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
    return {"index": i, **d, "spread_rms_deg": _spread_rms(e),
            "cloud_points": 0 if e.cloud_m is None else int(e.cloud_m.shape[0])}


def _show(args: argparse.Namespace) -> int:
    path = _lib_path(args.library)
    lib = GestureLibrary.load(path)
    if args.json:
        print(
            json.dumps(
                {
                    "source": str(path),
                    "format": "prosthand-gesture-library",
                    "version": lib.version,
                    "entries": [_entry_json(i, e) for i, e in enumerate(lib.entries)],
                }
            )
        )
    else:
        print(f"{path}: {len(lib.entries)} entries (format version {lib.version})")
        for i, e in enumerate(lib.entries):
            size = " x ".join(f"{v:.3f}" for v in e.size_m)
            synth = " SYNTHETIC" if e.provenance.get("synthetic") else ""
            r2 = e.fit.get("r2")
            fit = f" fit R2={np.mean(r2):.4f}" if r2 else ""
            demos = e.provenance.get("demos", [])
            used = sum(1 for d in demos if d.get("used", True))
            method = e.fit.get("method", "paper")
            print(
                f"[{i}] {e.class_name:<12} {e.hand:<5} size {size} m  D=[{e.function.d_min:.3f}, "
                f"{e.function.d_max:.3f}] m{fit} {method} demos={used}/{len(demos)}{synth}"
            )
            rms = _spread_rms(e)
            if rms is None:
                print("    spread (deg): -")
            else:
                assert e.spread is not None
                cells = " ".join(f"{n}={v:.1f}" for n, v in zip(DOF_NAMES, rms, strict=True))
                print(f"    spread (deg, RMS over D; {e.spread.takes} demos, {e.spread.source}): {cells}")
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
        sd = None if e.spread is None else np.degrees(e.spread.many(d))
        for j, ax in enumerate(axes.flat):
            (line,) = ax.plot(doc * 100, a[:, j], label=f"{e.class_name} ({e.hand})")
            if sd is not None:
                ax.fill_between(doc * 100, a[:, j] - sd[:, j], a[:, j] + sd[:, j], color=line.get_color(), alpha=0.15)
    axes.flat[0].legend(fontsize=7)
    _save(fig, out)


# --------------------------------------------------------------------------- eval


def _eval(args: argparse.Namespace) -> int:
    if args.loso:
        return _eval_loso(args)
    if args.demo_dir or args.grab:
        raise InputError("library eval: --demo-dir and --grab need --loso (without it give one --demo FILE)")
    if len(args.demo) != 1:
        raise InputError("library eval: give exactly one --demo FILE (or --loso with demonstrations)")
    lib = GestureLibrary.load(_lib_path(args.library))
    classes = load_class_list(args.classes) if args.classes else None
    demo = load_demonstration(args.demo[0], classes)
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


def _eval_loso(args: argparse.Namespace) -> int:
    from rt.gesture.evaluation import LosoData, loso

    if args.library:
        raise InputError("library eval --loso: builds its own libraries; give demonstrations, not LIB")
    if args.plot or args.no_reject:
        raise InputError("library eval --loso: --plot and --no-reject apply to one --demo only")
    demos = _load_sources(args)
    if not demos:
        raise InputError("library eval --loso: give demonstrations (--demo, --demo-dir or --grab)")
    data = LosoData(demos)
    if not any(len(g) >= 2 for g in data.groups):
        raise InputError("library eval --loso: no class has two or more demonstrations to hold one out")

    def progress(i: int, n: int, name: str) -> None:
        if not args.quiet:
            print(f"loso {i + 1}/{n}: {name}", file=sys.stderr, flush=True)

    res = loso(data, _pool_rules(args), progress=progress)
    if args.json:
        print(json.dumps(res))
        return 0
    methods = res["methods"]
    print("leave-one-sequence-out RMSE per class (deg, mean over the 6 DOFs)")
    print(f"{'class':<15} {'seq':>3} " + " ".join(f"{m:>12}" for m in methods))

    def cell(v: float | None) -> str:
        return f"{'-':>12}" if v is None else f"{v:12.2f}"

    for o in res["objects"]:
        print(f"{o['class']:<15} {o['sequences']:>3} " + " ".join(cell(o["rmse_deg"][m]) for m in methods))
    print(f"{'median':<15} {'':>3} " + " ".join(cell(res["median_rmse_deg"][m]) for m in methods))
    print(f"{'mean':<15} {'':>3} " + " ".join(cell(res["mean_rmse_deg"][m]) for m in methods))
    failed = {m: b["failed"] for m, b in res["builds"].items() if b["failed"]}
    print(f"failed builds: {failed or 'none'}; not scored (one sequence): {', '.join(res['skipped']) or '-'}")
    if "spread" in res:
        sp = res["spread"]
        print(f"pooled spread vs held-out: median z_rms {sp['median_z_rms']:.2f} (1 = right), "
              f"median within 1 sd {sp['median_within_1sd']:.2f}")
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
