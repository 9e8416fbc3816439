"""One TOML configuration for the whole controller, validated at load.

The schema below is the single source of truth: every key, its type, default,
allowed range and meaning. ``load_config(path)`` merges a user file over the
defaults and raises ``ConfigError`` naming *every* bad key (unknown keys, wrong
types, out-of-range values) at once. Units: SI unless a key's name says otherwise
(``*_deg``, ``*_ms``, ``*_hz``).

Sections are owned by the room that reads them; add keys to your own section only.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rt.errors import ConfigError


@dataclass(frozen=True)
class Key:
    kind: type | tuple[type, ...]
    default: Any
    doc: str
    check: Callable[[Any], str | None] | None = None  # returns a problem or None


def _range(lo: float | None = None, hi: float | None = None) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        if lo is not None and v < lo:
            return f"must be >= {lo}"
        if hi is not None and v > hi:
            return f"must be <= {hi}"
        return None

    return check


def _choice(*options: Any) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        return None if v in options else f"must be one of {', '.join(map(repr, options))}"

    return check


def _vec(n: int, lo: float | None = None, hi: float | None = None) -> Callable[[Any], str | None]:
    def check(v: Any) -> str | None:
        if len(v) != n:
            return f"must have {n} values, got {len(v)}"
        for x in v:
            if not isinstance(x, (int, float)) or isinstance(x, bool):
                return f"must hold numbers, got {x!r}"
            if not math.isfinite(x):
                return f"values must be finite numbers, got {x!r}"
            if lo is not None and x < lo:
                return f"values must be >= {lo}, got {x}"
            if hi is not None and x > hi:
                return f"values must be <= {hi}, got {x}"
        return None

    return check


NUM = (int, float)


def _grip_table(v: Any) -> str | None:
    for name, x in v.items():
        if not isinstance(name, str) or not name.strip():
            return f"class names must be non-empty strings, got {name!r}"
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            return f"{name}: must be a number of newtons, got {x!r}"
        if not math.isfinite(x) or not 0.1 <= x <= 20.0:
            return f"{name}: must be a finite force in 0.1..20 N, got {x!r}"
    return None


def _input_hw(v: Any) -> str | None:
    if len(v) == 0:
        return None
    if len(v) != 2 or any(isinstance(x, bool) or not isinstance(x, int) for x in v):
        return "must be [] or two integers [height, width]"
    if any(x < 64 or x > 1280 or x % 32 for x in v):
        return "height and width must be multiples of 32 in 64..1280"
    return None


def _cpu_ids(v: Any) -> str | None:
    if any(isinstance(x, bool) or not isinstance(x, int) or x < 0 for x in v):
        return "must hold CPU ids (integers >= 0)"
    return None

SCHEMA: dict[str, dict[str, Key]] = {
    "camera": {
        "source": Key(str, "auto", "auto | realsense | bag | folder | mcap | sim",
                      _choice("auto", "realsense", "bag", "folder", "mcap", "sim")),
        "path": Key(str, "", "recording path for source = bag | folder | mcap"),
        "width": Key(int, 640, "colour/depth width (px)", _choice(640, 848)),
        "height": Key(int, 480, "colour/depth height (px)", _choice(480,)),
        "fps": Key(int, 30, "camera frame rate", _choice(30, 60, 90)),
        "serial": Key(str, "", "RealSense serial number; empty = first device"),
        "timeout_s": Key(NUM, 1.0, "frame wait timeout (s)", _range(0.01, 10.0)),
        "imu": Key(bool, True, "read the camera's motion streams (D455 gyro + accelerometer; folder recordings: "
                   "imu.csv) and track the head's orientation from them (rt.perception.head_motion)"),
        "head_compensation": Key(bool, True, "keep the wrist and the objects in a gravity-aligned frame compensated for "
                                 "head rotation (needs camera.imu and a source with motion streams; else the camera "
                                 "frame, with the box tracker between detections)"),
    },
    "models": {
        "detector": Key(str, "detector_int8", "manifest name or .onnx path of the object detector: detector_int8 "
                        "(NanoDet-g, int8 convolutions, 320x416) or detector (the float NanoDet-g, 256x320)"),
        "detector_format": Key(str, "auto", "head format; auto = from the manifest"),
        "detector_classes": Key(str, "", "class-name file; empty = from the manifest"),
        "score_threshold": Key(NUM, 0.3, "detector score threshold", _range(0.0, 1.0)),
        "iou_threshold": Key(NUM, 0.45, "NMS IoU threshold", _range(0.0, 1.0)),
        "threads": Key(int, 2, "onnxruntime intra-op threads (hand models; the detector too when detector_threads = 0)", _range(1, 64)),
        "detector_threads": Key(int, 1, "onnxruntime intra-op threads of the object detector; 1 = the whole run on the "
                                "detector's own thread, none on the loop's core; 0 = models.threads", _range(0, 64)),
        "detector_input_hw": Key(list, [], "detector input [height, width] (px, multiples of 32) for a model with "
                                 "free height/width (the shipped NanoDet-g models); [] = the model's manifest input_hw "
                                 "(detector_int8: [320, 416], detector: [256, 320]) or its fixed size", _input_hw),
        "detector_spinning": Key(bool, False, "let idle onnxruntime threads of the detector spin (burns the core "
                                 "the control loop needs; off)"),
        "detector_cpus": Key(list, [], "CPU ids of the detector: its onnxruntime pool threads (detector_threads >= 2) "
                             "and the worker thread that calls Detector.pin_calling_thread(); [] = leave", _cpu_ids),
        "detector_graph_cache": Key(str, "auto", "folder of onnxruntime-optimised detector graphs saved at the first "
                                    "start and loaded later (skips graph optimisation); auto = "
                                    "$XDG_CACHE_HOME/prosthand/ort; empty = optimise at every start"),
        "detector_rate_hz": Key(NUM, 15.0, "object detector worker rate (Hz; one run of the default model costs ~30 ms of "
                                "CPU: 15 Hz is ~45 % of one core)", _range(0.1, 90.0)),
        "detector_zoom": Key(NUM, 2.0, "foveated detection (rt.perception.detector_zoom): one detector run in "
                             "detector_zoom_every looks at a window 1/zoom of the frame where the objects are, "
                             "scaled up to the network input (small objects zoom x larger, same cost); 1 = every "
                             "run on the whole frame (the paper's)", _range(1.0, 8.0)),
        "detector_zoom_every": Key(int, 2, "with detector_zoom > 1: every this many-th detector run is zoomed "
                                   "(2 = whole frame and window in turn)", _range(2, 100)),
        "detector_zoom_margin": Key(NUM, 0.5, "the zoomed windows cover the union of the boxes seen in the last 2 s, "
                                    "grown by this fraction of the window's size on each side (a missed neighbour "
                                    "lies beside a found object, a table spacing away)", _range(0.0, 4.0)),
        "depth_proposals": Key(bool, True, "also look for objects in the depth alone (rt.perception.depth_proposals): "
                               "what stands on the table plane away from the wrist and from the detector's boxes "
                               "is reported as class 'object' (the library maps it by size, a later detection names "
                               "it); false = detections only (the paper's)"),
        "proposal_every": Key(int, 4, "depth proposals run on every this many-th detector run", _range(1, 1000)),
        "proposal_step": Key(int, 8, "depth proposals read every this many-th pixel of the depth (px)", _range(2, 32)),
        "proposal_min_height_m": Key(NUM, 0.02, "depth proposals: least height above the table plane of an object's "
                                     "cell (m; above the D455's noise at arm's length)", _range(0.005, 0.2)),
        "proposal_max_height_m": Key(NUM, 0.35, "depth proposals: cells higher above the plane are not objects (m)",
                                     _range(0.05, 2.0)),
        "proposal_max_footprint_m": Key(NUM, 0.25, "depth proposals: a component longer than this across the plane "
                                        "is not an object (the arm, a wall) (m)", _range(0.02, 2.0)),
        "proposal_hand_clear_m": Key(NUM, 0.10, "depth proposals: a component with a point this close to the wrist is "
                                     "the hand (m)", _range(0.0, 1.0)),
        "proposal_score": Key(NUM, 0.15, "the score a depth proposal is reported with (a detection of the same object "
                              "outweighs it: rt.session.trial.ObjectIds)", _range(0.0, 1.0)),
        "detector_tracker": Key(bool, True, "feed a box tracker (rt.perception.box_tracker) with every detector result; "
                                "in the camera frame (no head compensation) the loop uses its predictions between "
                                "detector results"),
    },
    "hand": {
        "port": Key(str, "", "serial device (or CAN channel) of the hand; empty = none configured"),
        "protocol": Key(str, "native", "native | modbus", _choice("native", "modbus")),
        "transport": Key(str, "serial", "serial | can", _choice("serial", "can")),
        "can_interface": Key(str, "socketcan", "python-can interface for transport = can"),
        "baud": Key(int, 115200, "serial baud rate", _choice(19200, 57600, 115200, 921600, 1000000)),
        "id": Key(int, 1, "hand bus id", _range(1, 254)),
        "calibration": Key(str, "", "angle-map file; empty = the RH56 default"),
        "timeout_s": Key(NUM, 0.05, "reply timeout per request (s)", _range(0.001, 5.0)),
        "retries": Key(int, 2, "retries per request", _range(0, 10)),
        "speed": Key(int, 1000, "SPEED_SET for all DOFs (0..1000)", _range(0, 1000)),
        "force_limit": Key(int, 500, "FORCE_SET for all DOFs (0..1000)", _range(0, 1000)),
        "fault_recovery_s": Key(NUM, 60.0, "after an error latched in the hand (over-current, over-temperature, "
                                "stall): how long to keep the hand open and retry CLEAR_ERROR before the "
                                "session stops (s)", _range(1.0, 3600.0)),
        "bus_lost_ms": Key(NUM, 80.0, "bus watchdog: no answer for this long since the first unanswered request -> the "
                           "hand is lost, the safe state is declared and no motion command is written until it "
                           "answers again; 0 = off (ms)", _range(0.0, 10000.0)),
        "supersede_late_commands": Key(bool, True, "real time: a tracking command the hand thread takes so late (posted "
                                       "while it read back) that its write would still be on the bus when the loop's "
                                       "next command comes is replaced by that next one (hand_io.superseded; "
                                       "docs/runtime.md)"),
        "bus_recovery_s": Key(NUM, 5.0, "after a bus fault (no valid reply): how long to wait for the hand to answer "
                              "again before the session stops (s)", _range(0.1, 3600.0)),
    },
    "library": {
        "path": Key(str, "", "gesture library JSON; empty = the shipped default library"),
        "unknown_class": Key(str, "nearest_size", "a detected class with no entry: nearest_size (the entry whose "
                             "object is nearest in size, within unknown_size_tolerance; a bowl the detector calls "
                             "'orange' gets the bowl's gesture) | power_grasp (the default power grasp, the earlier rule)",
                             _choice("nearest_size", "power_grasp")),
        "unknown_size_tolerance": Key(NUM, 0.2, "nearest_size: largest size mismatch (|sorted sizes difference| / "
                                      "|entry size|) that still takes an entry", _range(0.0, 10.0)),
    },
    "loop": {
        "rate_hz": Key(int, 30, "control loop rate", _choice(30, 60, 90)),
        "margin_ms": Key(NUM, 2.0, "frame budget = period - margin", _range(0.0, 50.0)),
        "max_consecutive_misses": Key(int, 5, "safe stop after this many consecutive misses", _range(1, 1000)),
        "gc_freeze": Key(bool, True, "gc.freeze() after start-up and collect in idle slack"),
        "cpu_affinity": Key(list, [], "CPU ids to pin the process to; empty = leave"),
        "thread_cpus": Key(list, [], "CPU ids to pin the loop thread alone to (after the camera, detector and hand "
                           "threads started); with models.detector_cpus on another core the loop keeps a core to "
                           "itself; empty = leave", _cpu_ids),
        "sched_fifo": Key(bool, False, "request SCHED_FIFO (needs CAP_SYS_NICE)"),
        "sched_priority": Key(int, 10, "SCHED_FIFO priority", _range(1, 99)),
        "recover_frames": Key(int, 3, "on-time frames that end a degrade step (skip optional / hold)", _range(1, 1000)),
        "sim_render_ahead_ms": Key(NUM, 30.0, "SIL real time: render each frame this long before its capture time", _range(0.0, 200.0)),
        "defer_detector_warmup": Key(bool, True, "cold numba cache, real time: start the loop (hand commanded) while "
                                     "the detector path still compiles; the first trial starts once it runs"),
    },
    "control": {
        "preshape": Key(bool, True, "before the commit, pre-shape toward the leading object's F(D) as the estimator's "
                        "confidence grows (rt.control.anticipation; off = the paper's semi-fist until the commit; "
                        "MTR-GIE gives no confidence, so it is never pre-shaped)"),
        "preshape_prior": Key(NUM, 1.0, "with control.preshape: before the estimator names a leader (and as the least "
                              "pre-shape weight after), the semi-fist is blended this far (0..1) toward the mean F(D) "
                              "of every object on the table, each at its own distance; 0 = the semi-fist until the "
                              "estimator leads", _range(0.0, 1.0)),
        "preshape_from": Key(NUM, 0.5, "pre-shaping starts at this estimator confidence (0..1)", _range(0.0, 1.0)),
        "preshape_full": Key(NUM, 0.9, "the pre-shape is the leading object's F(D) from this confidence on (0..1)",
                             _range(0.0, 1.0)),
        "lead_s": Key(NUM, 0.12, "command F(D) at the distance the wrist will have this long from now (the hand's "
                      "command-to-motion latency and rate limit; 0 = the paper's F(D) of the current D) (s)",
                      _range(0.0, 1.0)),
        "speed_envelope": Key(NUM, 0.0, "0..1: raise each DOF's F(D) command this far toward the earliest pose from which "
                              "the DOF can still follow F the rest of the reach at control.dof_speed_deg_s (the wrist's "
                              "approach speed from D's slope; rt.control.anticipation.SpeedEnvelope); 0 (default) = F(D), as the paper",
                              _range(0.0, 1.0)),
        "dof_speed_deg_s": Key(list, [185.6, 185.6, 185.6, 185.6, 62.3, 102.8], "per DOF: the hand's closing speed at "
                               "SPEED_SET 1000 (deg/s; default: the RH56DFX's 2000 / 1600 / 1380 register units/s over "
                               "the default angle map), scaled by hand.speed; 0 = no speed envelope for that DOF",
                               _vec(6, 0.0, 2000.0)),
        "handover": Key(str, "no_reversal", "at the commit, a DOF already closed past the committed object's F(D) "
                        "(by the pre-shape or the semi-fist) holds its commanded angle until F(D) reaches it instead of "
                        "opening first and closing again (never past the two-stage boundary before F's final angle): "
                        "no_reversal | direct (the paper's: F(D) at once)", _choice("no_reversal", "direct")),
        "controller": Key(str, "sggm", "sggm (the paper's SG-GM: F(D) of the committed object) | static-mc (the paper's "
                          "Static-MC baseline: the object's final static gesture closed at control.static_speed_deg_s on the "
                          "user's myoelectric trigger; SIL only, where the simulated user selects and triggers)",
                          _choice("sggm", "static-mc")),
        "force_threshold_n": Key(NUM, 4.0, "the grip target (N): with control.grip_mode squeeze the force the thumb "
                                 "opposes the fingers with (they share it); with per_dof (the paper's) every DOF locks "
                                 "at it", _range(0.0, 20.0)),
        "grip_mode": Key(str, "squeeze", "squeeze (default: control.force_threshold_n is the grip's squeeze, read on the "
                         "thumb bend, which carries the sum of the opposing fingers' forces; the fingers close at a touch "
                         "share, then share the target between those in contact, docs/tuning.md) | per_dof (the paper's "
                         "grip tightening: each DOF locks at control.force_threshold_n, so the thumb reads the fingers' "
                         "sum)", _choice("squeeze", "per_dof")),
        "grip_force_by_class": Key(dict, {"bottle": 7.0, "pitcher": 11.0},
                                   "grip target per object class (N), in place of control.force_threshold_n for that "
                                   "class (a heavier object needs a firmer squeeze: friction 0.5 holds m g / (2 x 0.5) N; "
                                   "a 1 l pitcher ~9 N); {} = one target for all", _grip_table),
        "grip_finger_min_n": Key(NUM, 1.3, "squeeze: a finger's share of the grip target is never below this (N)",
                                 _range(0.0, 20.0)),
        "squeeze_travel_deg": Key(NUM, 5.0, "squeeze: a finger in contact is commanded this far past its lock angle "
                                  "while the firmware's force stop raises it to its share (deg)", _range(0.0, 30.0)),
        "squeeze_timeout_s": Key(NUM, 1.0, "squeeze: the fingers have this long to reach their share (-> HOLD) (s)",
                                 _range(0.0, 10.0)),
        "max_force_n": Key(NUM, 0.0, "a locked DOF pushed harder than this (the object pressed into the finger as "
                           "the wrist moves on) yields: its command opens (up to control.yield_rate_deg_s, in proportion to "
                           "the excess) until the "
                           "force is below again; keeps the actuators out of over-current (N; 0 = off)",
                           _range(0.0, 50.0)),
        "yield_rate_deg_s": Key(NUM, 30.0, "how fast a DOF above control.max_force_n opens, at twice that "
                                "force or more (deg/s)", _range(1.0, 1000.0)),
        "success_min_force_n": Key(NUM, 1.0, "real session: a grasp succeeds when the thumb and the class's fingers "
                                   "push at least this (N) at grasp_done", _range(0.0, 20.0)),
        "extra_contraction_deg": Key(NUM, 5.0, "grip tightening: extra closing when no contact (deg)", _range(0.0, 30.0)),
        "semi_fist": Key(list, [30.0, 30.0, 30.0, 30.0, 10.0, 30.0], "intent-stage pose, alpha degrees [6]", _vec(6, -90.0, 180.0)),
        "open_pose": Key(list, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "safe open pose, alpha degrees [6]", _vec(6, -90.0, 180.0)),
        "max_rate_deg_s": Key(NUM, 300.0, "rate limit of commanded angles (deg/s)", _range(1.0, 5000.0)),
        "tracking_lost_s": Key(NUM, 0.3, "hold the last safe pose after tracking is lost this long", _range(0.0, 10.0)),
        "stale_frame_ms": Key(NUM, 30.0, "never command from a frame older than this", _range(1.0, 1000.0)),
        "hold_s": Key(NUM, 0.5, "hold time before the grasp counts as done", _range(0.0, 60.0)),
        "angle_tolerance_deg": Key(NUM, 3.0, "a DOF has reached its target angle within this (deg)", _range(0.1, 30.0)),
        "max_target_shift_m": Key(NUM, 0.03, "after the commit, a new estimate of the target farther than this from the committed one is not taken (objects are static; the approaching hand corrupts late estimates) (m)", _range(0.0, 1.0)),
        "grasp_end_margin_m": Key(NUM, 0.01, "grasping ends when D <= d_min of F + this (m)", _range(0.0, 0.2)),
        "grasp_stop_s": Key(NUM, 0.5, "grasping also ends when D has not shrunk by 5 mm for this long at DoC >= grasp_stop_doc (s)", _range(0.05, 10.0)),
        "grasp_stop_doc": Key(NUM, 0.8, "DoC of F (0..1) from which a stopped wrist ends the grasping stage", _range(0.0, 1.0)),
        "tighten_rate_deg_s": Key(NUM, 30.0, "speed of the extra contraction while tightening (deg/s)", _range(0.1, 1000.0)),
        "tighten_timeout_s": Key(NUM, 2.0, "tightening ends (-> HOLD) after this long at the latest (s)", _range(0.05, 60.0)),
        "feedback_max_age_s": Key(NUM, 0.1, "tightening only acts on hand readback younger than this (s)", _range(0.001, 10.0)),
        "two_stage_closing": Key(bool, True, "close fast to control.approach_zone_deg before the gesture's final angles, "
                                 "then at control.approach_speed into the object (the RH56's force stop overshoots "
                                 "3x at full speed); false = hand.speed all the way (the paper's controller)"),
        "approach_speed": Key(int, 25, "SPEED_SET (0..1000) of the final approach; the published RH56DFX force stop "
                              "overshoots <= 5 % at <= 25", _range(1, 1000)),
        "approach_zone_deg": Key(list, [4.0, 4.0, 4.0, 4.0, 4.0, 0.0], "per DOF: the fast stage ends this far "
                                 "before the committed gesture's final angle (deg; 0 = this DOF never slows)",
                                 _vec(6, 0.0, 90.0)),
        "unknown_approach_zone_deg": Key(list, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "per DOF: the zone for a target "
                                         "whose class has no library entry (a depth proposal 'object', an entry "
                                         "matched by size, the default power grasp), whose borrowed gesture does not "
                                         "know where contact comes; the larger of this and approach_zone_deg is used "
                                         "(deg; zeros = approach_zone_deg alone)", _vec(6, 0.0, 90.0)),
        "approach_settle_s": Key(NUM, 0.1, "the command waits at the zone boundary this long after the slow speed "
                                 "was requested (the firmware acts ~60 ms late) (s)", _range(0.0, 2.0)),
        "approach_extra_s": Key(NUM, 2.0, "two-stage closing: tightening may last this much longer than "
                                "control.tighten_timeout_s while a DOF is in the slow approach (7 deg at SPEED_SET 25 "
                                "take ~1.5 s) (s)", _range(0.0, 60.0)),
        "contact_force_n": Key(NUM, 0.3, "a DOF that feels this force during the fast stage slows at once (N)",
                               _range(0.0, 20.0)),
        "force_set_from_target": Key(bool, True, "FORCE_SET per DOF = control.force_threshold_n through the calibration's "
                                     "force map (the firmware stops at the grip target); false = hand.force_limit raw"),
        "static_grasp": Key(list, [70.0, 70.0, 70.0, 70.0, 35.0, 60.0], "Static-MC fixed grasp pose, alpha degrees [6]", _vec(6, -90.0, 180.0)),
        "static_speed_deg_s": Key(NUM, 60.0, "Static-MC constant opening/closing speed (deg/s)", _range(0.1, 1000.0)),
    },
    "intent": {
        "method": Key(str, "reach-goal", "reach-goal (default: goal inference on the objects' pre-grasp points, docs/intent.md) | mtr-gie (the paper's) | head-vmc | hand-vmc | static-mc", _choice("reach-goal", "mtr-gie", "head-vmc", "hand-vmc", "static-mc")),
        "hand_side": Key(str, "right", "prosthesis side", _choice("right", "left")),
        "replay_late_objects": Key(bool, True, "an object first found after the reach began, before the commit, joins "
                                   "the candidates: the estimator restarts on the whole table and replays the trial's "
                                   "wrist path so far (gravity-aligned tracking frame only); false = the earlier rule "
                                   "(a new object restarts the estimate only before the wrist has moved 5 cm)"),
        "min_points": Key(int, 3, "MTR-GIE: no estimate from fewer wrist samples (paper: n >= 3)", _range(3, 1000)),
        "still_m": Key(NUM, 0.01, "MTR-GIE: no estimate while the track's RMS spread is below this (m)", _range(0.0, 1.0)),
        "commit_frames": Key(int, 8, "MTR-GIE commit: same running estimate over this many frames", _range(1, 1000)),
        "min_travel_m": Key(NUM, 0.2, "MTR-GIE commit: wrist at least this far from its first sample (m)", _range(0.0, 2.0)),
        "min_travel_frac": Key(NUM, 0.45, "MTR-GIE commit: travel needed = min(min_travel_m, this x first wrist-to-target distance); 0 = min_travel_m alone", _range(0.0, 1.0)),
        "single_object_travel_m": Key(NUM, 0.05, "MTR-GIE and reach-goal commit with exactly one (confirmed) object on the table: travel needed (m), nothing to tell apart", _range(0.0, 2.0)),
        "forget_s": Key(NUM, 0.2, "MTR-GIE: time constant of exponential forgetting of old samples (s); 0 = all samples weigh equally (plain eq. 8)", _range(0.0, 100.0)),
        "goal_lateral_m": Key(NUM, 0.05, "reach-goal: pre-grasp point this far to the hand's side of each object, across its approach from the first wrist sample (m)", _range(-0.5, 0.5)),
        "goal_short_m": Key(NUM, 0.06, "reach-goal: pre-grasp point this far short of each object along its approach (m)", _range(-0.5, 0.5)),
        "goal_step_m": Key(NUM, 0.04, "reach-goal: heading = direction of the last this much of the wrist path (m); larger = less tracking noise, more lag", _range(0.005, 0.5)),
        "goal_sigma_deg": Key(NUM, 10.0, "reach-goal: angular tolerance of the heading toward a goal once the wrist is past its peak speed (deg)", _range(0.5, 90.0)),
        "goal_sigma_early_deg": Key(NUM, 45.0, "reach-goal: angular tolerance before the peak speed, while a reach lifts off and swings in (deg; kinesis: 45-70 deg rms)", _range(0.5, 180.0)),
        "goal_sigma_m": Key(NUM, 0.02, "reach-goal: metric tolerance of the heading close to a goal (m)", _range(0.0001, 1.0)),
        "goal_peak_ratio": Key(NUM, 0.9, "reach-goal: the wrist is past its peak speed once its speed falls below this fraction of the peak so far", _range(0.0, 1.0)),
        "goal_peak_frames": Key(int, 2, "reach-goal: ... for this many frames in a row (tracking noise must not fake the peak)", _range(1, 100)),
        "goal_settle_frac": Key(NUM, 0.5, "reach-goal: the tolerance narrows from goal_sigma_early_deg to goal_sigma_deg over this fraction of the way to the goals (or at the peak speed, if earlier; kinesis: heading error 45-70 deg rms early, ~17 deg by half of the way); 0 = only the peak", _range(0.0, 1.0)),
        "goal_curvature_gain": Key(NUM, 1.0, "reach-goal: weight of the path's curvature in the predicted heading (0 = straight extrapolation)", _range(0.0, 2.0)),
        "goal_memory_m": Key(NUM, 0.04, "reach-goal: the evidence is averaged over about this much of the path (m); 0 = the latest frame only", _range(0.0, 10.0)),
        "goal_stop_tau_s": Key(NUM, 0.0, "reach-goal: stop-point cue, past the peak speed a goal farther along the heading than speed x this (s) is penalised; 0 = off", _range(0.0, 10.0)),
        "goal_stop_sigma_m": Key(NUM, 0.05, "reach-goal: tolerance of the stop-point cue (m)", _range(0.001, 10.0)),
        "goal_plane_weight": Key(NUM, 0.0, "reach-goal: log-likelihood bonus of the paper's MTR-GIE running estimate (the planes as one cue; uses the MTR-GIE keys); 0 = off", _range(0.0, 100.0)),
        "goal_other_side_p": Key(NUM, 0.0, "reach-goal: prior probability that the hand stops on the other side of an object (a mirrored pre-grasp point); 0 = never", _range(0.0, 0.5)),
        "goal_min_speed_m_s": Key(NUM, 0.05, "reach-goal: slower wrist motion gives no heading (m/s)", _range(0.001, 10.0)),
        "goal_commit_posterior": Key(NUM, 0.85, "reach-goal commit: posterior of the running object at least this ...", _range(0.0, 1.0)),
        "goal_commit_frames": Key(int, 3, "reach-goal commit: ... over this many consecutive frames of the same object", _range(1, 1000)),
        "goal_min_travel_m": Key(NUM, 0.05, "reach-goal commit: never before the wrist has travelled this far from its first sample (m)", _range(0.0, 2.0)),
        "goal_fallback_frac": Key(NUM, 0.8, "reach-goal commit: at the latest once the wrist has covered this fraction of the way to the running goal", _range(0.0, 1.0)),
        "head_vmc_radius_m": Key(NUM, 0.1, "Head-VMC: sphere radius around each object (m)", _range(0.001, 2.0)),
        "hand_vmc_fov_deg": Key(NUM, 87.0, "Hand-VMC: full horizontal field of view of the hand camera (deg)", _range(1.0, 179.0)),
        "hand_vmc_max_range_m": Key(NUM, 0.5, "Hand-VMC: objects farther than this are removed (depth filter, m)", _range(0.01, 10.0)),
        "hand_vmc_dwell_s": Key(NUM, 0.2, "Hand-VMC: same object nearest the image centre this long (s)", _range(0.0, 10.0)),
        "hand_vmc_axis_window_s": Key(NUM, 0.15, "Hand-VMC: optical axis = wrist displacement over this window (s)", _range(0.01, 2.0)),
    },
    "sim": {
        "trials": Key(int, 4, "trials per SIL session", _range(1, 100000)),
        "seed": Key(int, 0, "SIL random seed"),
        "layout": Key(str, "multi", "multi (three objects in a row) | single (one object 0.45 m from the wrist)", _choice("multi", "single")),
        "spacing_m": Key(NUM, 0.0, "object spacing of the multi layout (m); 0 = drawn per trial from 0.30/0.25/0.20/0.15", lambda v: None if v == 0 or 0.10 <= v <= 0.60 else "must be 0 or in 0.10..0.60"),
        "head_turn_gain": Key(NUM, 0.35, "fraction of the way the head's gaze turns from its rest point toward the intended object", _range(0.0, 1.0)),
        "head_motion": Key(str, "gaze", "SIL head motion (rt.sim.head): gaze (the gaze turns toward the intended object, "
                           "head_turn_gain) | look_around (the gaze turn plus a glance away during the reach) | still",
                           _choice("still", "gaze", "look_around")),
        "head_look_deg": Key(NUM, 20.0, "look_around: yaw amplitude of the glance (deg; side drawn per trial)", _range(0.0, 90.0)),
        "head_look_pitch_deg": Key(NUM, 5.0, "look_around: pitch amplitude of the glance, up (deg)", _range(-45.0, 45.0)),
        "head_look_s": Key(NUM, 1.0, "look_around: out-and-back duration of the glance (s)", _range(0.1, 10.0)),
        "head_look_at": Key(NUM, 0.25, "look_around: the glance starts at this fraction of the reach", _range(-1.0, 2.0)),
        "head_sway_deg": Key(NUM, 0.0, "continuous head sway amplitude on top of the motion (deg; 0 = none)", _range(0.0, 10.0)),
        "head_pivot_m": Key(NUM, 0.0, "the head turns about a neck pivot this far behind the camera (m; 0 = about the "
                            "camera centre)", _range(0.0, 0.3)),
        "imu": Key(bool, True, "the SIL camera has the D455's IMU (gyro + accelerometer samples with each frame, rt.sim.imu)"),
        "imu_gyro_hz": Key(NUM, 200.0, "SIL IMU gyro rate (Hz; D455: 200 or 400)", _range(10.0, 2000.0)),
        "imu_accel_hz": Key(NUM, 62.5, "SIL IMU accelerometer rate (Hz; D455: 62.5 or 250, units after mid 2022: 100 or 200)",
                            _range(10.0, 2000.0)),
        "imu_noise_scale": Key(NUM, 1.0, "SIL IMU white noise x the BMI055 data-sheet densities (0 = none)", _range(0.0, 100.0)),
        "imu_bias_scale": Key(NUM, 1.0, "SIL IMU bias sigma x the BMI055 typical offsets (1 deg/s, 60 mg; 0 = none)",
                              _range(0.0, 100.0)),
        "depth_noise_k": Key(NUM, 0.005, "D455 depth noise sigma = k * z^2 (1/m); 0.005 = 2 % at 4 m", _range(0.0, 0.1)),
        "frame_drop_p": Key(NUM, 0.01, "probability that the sim camera drops a frame", _range(0.0, 0.5)),
        "detector_model": Key(str, "calibrated", "SIL detector stage: calibrated (as the shipped detector treats real objects: occlusion, score-dependent misses, class confusion; rt/sim/detector_calibration.json) | geometric (true classes, projected boxes, no occlusion)", _choice("calibrated", "geometric")),
        "detector_miss_p": Key(NUM, 0.03, "SIL detector stage: extra probability of missing an object per call, independent of the calibrated misses", _range(0.0, 1.0)),
        "detector_edge_sigma_px": Key(NUM, 2.0, "SIL detector stage: box edge noise (px, 1 sigma)", _range(0.0, 50.0)),
        "detector_min_visible": Key(NUM, 0.15, "SIL detector stage: an object whose visible fraction (not occluded, inside the image) is below this is not reported", _range(0.0, 1.0)),
        "reach_model": Key(str, "human", "the simulated user's wrist path: human (statistics of real reaches, rt/sim/reach_stats.py: GRAB's table-top approaches) | human-kinesis (the earlier default: kinesis' bow, 0.18 of the chord) | minjerk (straight minimum-jerk line with a symmetric bump)", _choice("human", "human-kinesis", "minjerk")),
        "reach_slowdown": Key(NUM, 1.5, "human reach model: a prosthesis wearer's reach takes this times a healthy reach's duration (kinesis)", _range(0.5, 5.0)),
        "hold_s": Key(NUM, 1.5, "how long the simulated user holds still at the grasp point (s)", _range(0.0, 30.0)),
        "min_hold_force_n": Key(NUM, 1.0, "grasp success: every required DOF pushes at least this (N)", _range(0.0, 20.0)),
        "render": Key(str, "auto", "SIL camera render: auto (roi in --fast sessions unless a listener reads whole frames, "
                      "else full) | full (every pixel of every frame) | roi (only the pixels the pipeline reads: around the "
                      "wrist marker, and the objects and detection boxes when the detector runs; --fast only; docs/sim.md)",
                      _choice("auto", "full", "roi")),
        "emg_trigger_delay_s": Key(NUM, 0.3, "Static-MC: the simulated user's myoelectric close trigger comes this long after "
                                   "the wrist has arrived (s)", _range(0.0, 5.0)),
        "hand_model": Key(str, "realistic", "emulated hand: realistic (the RH56DFX as published: firmware latencies, "
                          "speed-dependent force-stop overshoot) | ideal (commands act at once, no overshoot; for "
                          "throughput tests)", _choice("realistic", "ideal")),
    },
    "service": {
        "watchdog_s": Key(NUM, 5.0, "systemd WatchdogSec", _range(1.0, 600.0)),
        "nice": Key(int, -5, "Nice= of the unit", _range(-20, 19)),
        "cpu_affinity": Key(list, [], "CPUAffinity= of the unit; empty = none"),
    },
}


class Section:
    """Attribute access to one validated section."""

    def __init__(self, name: str, values: dict[str, Any]) -> None:
        self._name = name
        self.__dict__.update(values)

    def as_dict(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if not k.startswith("_")}

    def __repr__(self) -> str:
        return f"Section({self._name}, {self.as_dict()})"


class Config:
    """The validated configuration: ``cfg.hand.port``, ``cfg.loop.rate_hz`` …"""

    def __init__(self, sections: dict[str, dict[str, Any]], source: str) -> None:
        self.source = source
        self._sections = {name: Section(name, vals) for name, vals in sections.items()}
        for name, section in self._sections.items():
            setattr(self, name, section)

    def as_dict(self) -> dict[str, dict[str, Any]]:
        return {name: s.as_dict() for name, s in self._sections.items()}


def _short(value: Any, limit: int = 80) -> str:
    """``repr`` of a value, cut to one short line for an error message."""
    text = repr(value).replace("\n", " ")
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _type_ok(value: Any, kind: type | tuple[type, ...]) -> bool:
    if isinstance(value, bool) and kind is not bool and kind != (bool,):
        return False  # TOML booleans are not numbers here
    return isinstance(value, kind)


def validate(data: dict[str, Any], source: str = "<config>") -> tuple[dict[str, dict[str, Any]], list[str]]:
    """Merge ``data`` over the defaults; return (sections, problems)."""
    problems: list[str] = []
    merged: dict[str, dict[str, Any]] = {
        name: {k: (list(key.default) if isinstance(key.default, list)
                   else dict(key.default) if isinstance(key.default, dict) else key.default) for k, key in keys.items()}
        for name, keys in SCHEMA.items()
    }
    for section, body in data.items():
        if section not in SCHEMA:
            problems.append(f"{source}: unknown section [{section}] (known: {', '.join(SCHEMA)})")
            continue
        if not isinstance(body, dict):
            problems.append(f"{source}: [{section}] must be a table, got {type(body).__name__}")
            continue
        for key, value in body.items():
            spec = SCHEMA[section].get(key)
            dotted = f"{section}.{key}"
            if spec is None:
                problems.append(f"{source}: unknown key {dotted}")
                continue
            if not _type_ok(value, spec.kind):
                want = spec.kind.__name__ if isinstance(spec.kind, type) else "number"
                problems.append(f"{source}: {dotted} = {_short(value)}: expected {want}")
                continue
            if isinstance(value, float) and not math.isfinite(value):
                problems.append(f"{source}: {dotted} = {value!r}: expected a finite number")
                continue
            if spec.check is not None:
                problem = spec.check(value)
                if problem:
                    problems.append(f"{source}: {dotted} = {_short(value)}: {problem}")
                    continue
            merged[section][key] = value
    return merged, problems


def load_config(path: str | Path | None = None, overrides: dict[str, dict[str, Any]] | None = None) -> Config:
    """Load and validate a config file (None = embedded defaults) plus overrides."""
    data: dict[str, Any] = {}
    source = "<defaults>"
    if path is not None:
        p = Path(path)
        source = str(p)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError(f"config file not found: {p}") from None
        except UnicodeDecodeError as exc:
            raise ConfigError(f"{p}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start}): "
                              "not a TOML config") from None
        except OSError as exc:
            raise ConfigError(f"{p}: cannot read the config: {exc.strerror or exc}") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    for section, body in (overrides or {}).items():
        data.setdefault(section, {}).update(body)
    sections, problems = validate(data, source)
    if problems:
        raise ConfigError("; ".join(problems))
    return Config(sections, source)


#: The paper's methods where this project's defaults differ (``prosthand config show
#: --paper``): MTR-GIE, the semi-fist until the commit, F(D) of the current D from the
#: commit on, one-speed closing, every DOF locked at the force threshold.
PAPER_OVERRIDES: dict[str, dict[str, Any]] = {
    "models": {"detector_zoom": 1.0, "depth_proposals": False},
    "intent": {"method": "mtr-gie"},
    "control": {"preshape": False, "preshape_prior": 0.0, "lead_s": 0.0, "handover": "direct", "two_stage_closing": False, "grip_mode": "per_dof"},
}


def default_toml(overrides: dict[str, dict[str, Any]] | None = None) -> str:
    """The full default configuration as commented TOML (``prosthand config show``), with
    ``overrides`` (e.g. ``PAPER_OVERRIDES``) in place of the defaults they name."""
    over = overrides or {}
    lines: list[str] = []
    for section, keys in SCHEMA.items():
        lines.append(f"[{section}]")
        for name, key in keys.items():
            lines.append(f"# {key.doc}")
            if name in over.get(section, {}):
                lines.append(f"# (default: {_toml_value(key.default)})")
                lines.append(f"{name} = {_toml_value(over[section][name])}")
            else:
                lines.append(f"{name} = {_toml_value(key.default)}")
        lines.append("")
    return "\n".join(lines)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }" if v else "{}"
    return repr(v)


def _toml_key(k: str) -> str:
    return k if k and all(c.isalnum() or c in "-_" for c in k) else _toml_value(k)
