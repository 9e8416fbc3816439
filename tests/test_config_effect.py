"""Every config key takes effect where its documentation says (docs/tuning.md, rt/config.py):
each table row changes one key away from its default and observes the component that
should use it, as the session builds it (the SIL rig and the pipeline on it)."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest

from rt.cli import main
from rt.config import SCHEMA, load_config
from rt.rigs import rig_for
from rt.session import RunOptions, Session
from rt.session.pipeline import Pipeline


def _rig(overrides: dict[str, dict[str, Any]], fast: bool = True):
    cfg = load_config(None, overrides=overrides)
    return cfg, rig_for(cfg, sim=True, fast=fast, rate_hz=int(cfg.loop.rate_hz), seed=int(cfg.sim.seed))


@contextmanager
def _pipeline(overrides: dict[str, dict[str, Any]]) -> Iterator[Pipeline]:
    """The pipeline a ``--sim --fast`` session builds with ``overrides`` (its rig opened)."""
    from rt.runtime.events import EventLog as Log

    cfg, rig = _rig(overrides)
    rig.open()
    try:
        yield Pipeline(cfg=cfg, opts=RunOptions(sim=True, fast=True), rig=rig, events=Log(), rate_hz=int(cfg.loop.rate_hz))
    finally:
        rig.close()


# ---------------------------------------------------------------------------- [sim]
def _dropped_fraction(rig) -> float:
    return float(np.mean([rig.world.frame_dropped(k) for k in range(4000)]))


def _detections(rig) -> int:
    """Detections of the SIL detector stage on 10 rendered frames of trial 0."""
    rig.camera.open()
    rig.world.new_trial(0, 0.0)
    n = 0
    for _ in range(10):
        rig.clock.advance_ns(rig.camera.period_ns)
        n += len(rig.sim_detector.detect_frame(rig.camera.read(1.0)))
    return n


def _box_error_px(rig) -> float:
    """RMS error of the detected boxes' left edges against the true projected boxes, 10 frames."""
    rig.camera.open()
    rig.world.new_trial(0, 0.0)
    err = []
    for _ in range(10):
        rig.clock.advance_ns(rig.camera.period_ns)
        frame = rig.camera.read(1.0)
        true = {cls: box for _, cls, box, _ in rig.sim_detector.true_boxes(frame.timestamp_s)}
        err += [d.box[0] - true[d.class_name][0] for d in rig.sim_detector.detect_frame(frame) if d.class_name in true]
    return float(np.sqrt(np.mean(np.square(err))))


def _grasp_ok_at(rig, force_n: float) -> bool:
    """The world's success rule for a grasp pushing ``force_n`` on every DOF, fingers closed."""
    spec = rig.world.new_trial(0, 0.0)
    t = spec.onset_s + spec.reach_duration_s + 0.1
    ok, _ = rig.world.grasp_success(np.full(6, force_n), np.radians([80.0] * 5 + [60.0]), t=t)
    return bool(ok)


def _closes_1s_after_arrival(rig) -> bool:
    """Static-MC: whether the simulated user's close trigger has come 1 s after the wrist arrived."""
    rig.camera.open()
    rig.new_scene(0)
    return rig.user_input(rig.reach_end_ns() + 1_000_000_000).close


def _hand_latency_s(rig) -> tuple:
    """The emulated hand's firmware command latency (lo, hi) once the rig has opened its link."""
    rig.open()
    try:
        return rig.link.model.params.command_latency_s
    finally:
        rig.close()


def _yaw_deg(rig, when: str = "glance") -> float:
    """The camera's viewing yaw (deg) in trial 0: at the look-around glance's peak, or at 0.5 s."""
    from rt.sim.d455 import yaw_pitch_of

    spec = rig.world.new_trial(0, 0.0)
    hp = rig.world.head.params
    t = spec.onset_s + hp.look_at * spec.reach_duration_s + hp.look_s / 2 if when == "glance" else 0.5
    return math.degrees(yaw_pitch_of(rig.world.camera_pose_at(t).rot_wc[:, 2])[0])


def _camera_pos_at_end(rig) -> np.ndarray:
    spec = rig.world.new_trial(0, 0.0)
    return rig.world.camera_pose_at(spec.end_s).pos


def _imu_counts(rig) -> tuple:
    rig.world.new_trial(0, 0.0)
    imu = rig.world.imu_between(0.0, 1.0)
    return None if imu is None else (len(imu.gyro), len(imu.accel))


def _gyro_at_rest(rig) -> tuple[float, float]:
    """(sample std, |mean|) of the gyro's x axis over the first 0.3 s (the head is still)."""
    rig.world.new_trial(0, 0.0)
    g = rig.world.imu_between(0.0, 0.3).gyro[:, 1]
    return float(np.std(g)), float(abs(np.mean(g)))


SIM_ROWS: list[tuple[str, Any, Callable[[Any], Any], Callable[[Any, Any], bool]]] = [
    ("head_motion", "look_around", _yaw_deg, lambda new, old: abs(new - old) > 10.0),
    ("head_look_deg", 35.0, lambda rig: rig.world.head.params.look_deg, lambda new, old: new == 35.0 != old),
    ("head_look_pitch_deg", -3.0, lambda rig: rig.world.head.params.look_pitch_deg, lambda new, old: new == -3.0 != old),
    ("head_look_s", 2.0, lambda rig: rig.world.head.params.look_s, lambda new, old: new == 2.0 != old),
    ("head_look_at", 0.6, lambda rig: rig.world.head.params.look_at, lambda new, old: new == 0.6 != old),
    ("head_sway_deg", 3.0, lambda rig: _yaw_deg(rig, "start"), lambda new, old: abs(new - old) > 0.05),
    ("head_pivot_m", 0.12, _camera_pos_at_end, lambda new, old: 0.005 < float(np.linalg.norm(new - old)) < 0.1),
    ("imu", False, _imu_counts, lambda new, old: new is None and old is not None),
    ("imu_gyro_hz", 400.0, _imu_counts, lambda new, old: new[0] == 400 and old[0] == 200),
    ("imu_accel_hz", 250.0, _imu_counts, lambda new, old: new[1] == 250 and old[1] in (62, 63)),
    ("imu_noise_scale", 0.0, _gyro_at_rest, lambda new, old: new[0] < 1e-9 < old[0]),
    ("imu_bias_scale", 0.0, _gyro_at_rest, lambda new, old: new[1] < 0.002 < old[1]),
    ("trials", 7, lambda rig: rig.default_trials, lambda new, old: new == 7),
    ("seed", 11, lambda rig: rig.world.new_trial(0, 0.0).intended_class + str(rig.world.seed),
     lambda new, old: new != old and new.endswith("11")),
    ("layout", "single", lambda rig: len(rig.world.new_trial(0, 0.0).objects), lambda new, old: new == 1 and old == 3),
    ("spacing_m", 0.30, lambda rig: {rig.world.new_trial(i, 0.0).spacing_m for i in range(6)},
     lambda new, old: new == {0.30} and len(old) > 1),
    ("head_turn_gain", 0.0, lambda rig: rig.world.head_turn_gain, lambda new, old: new == 0.0 and old > 0),
    ("depth_noise_k", 0.02, lambda rig: rig.world.sensor.depth_k_per_m, lambda new, old: new == 0.02 != old),
    ("frame_drop_p", 0.4, _dropped_fraction, lambda new, old: 0.35 < new < 0.45 and old < 0.05),
    ("detector_miss_p", 1.0, _detections, lambda new, old: new == 0 and old > 0),
    ("detector_edge_sigma_px", 20.0, _box_error_px, lambda new, old: new > 4 * old),
    ("hold_s", 4.0, lambda rig: rig.world.new_trial(0, 0.0).end_s, lambda new, old: math.isclose(new - old, 2.5, abs_tol=1e-6)),
    ("min_hold_force_n", 8.0, lambda rig: _grasp_ok_at(rig, 5.0), lambda new, old: old and not new),
    ("detector_model", "geometric", lambda rig: rig.sim_detector.description,
     lambda new, old: "(geometric)" in new and "(geometric)" not in old),
    ("detector_min_visible", 0.9, lambda rig: rig.sim_detector.min_visible, lambda new, old: new == 0.9 != old),
    ("emg_trigger_delay_s", 2.0, _closes_1s_after_arrival, lambda new, old: old and not new),
    ("hand_model", "ideal", _hand_latency_s, lambda new, old: new == (0.0, 0.0) and old[0] > 0.04),
    ("reach_model", "minjerk", lambda rig: type(rig.world.new_trial(0, 0.0) and rig.world._t().plan).__name__,
     lambda new, old: new == "ReachPlan" and old == "HumanReachPlan"),
    ("reach_slowdown", 3.0, lambda rig: rig.world.new_trial(0, 0.0).reach_duration_s,
     lambda new, old: math.isclose(new, 2.0 * old, rel_tol=1e-6)),
    ("render", "full", lambda rig: rig.world.render_mode, lambda new, old: new == "full" and old == "roi"),
]


def test_the_sim_table_covers_every_sim_key():
    assert {row[0] for row in SIM_ROWS} == set(SCHEMA["sim"])


@pytest.mark.parametrize(("key", "value", "observe", "changed"), SIM_ROWS, ids=[r[0] for r in SIM_ROWS])
def test_each_sim_key_changes_the_sil_rig(key, value, observe, changed):
    _, default_rig = _rig({})
    _, rig = _rig({"sim": {key: value}})
    old, new = observe(default_rig), observe(rig)
    assert changed(new, old), (key, value, old, new)


def test_a_sim_config_changes_the_session_that_run_builds(tmp_path):
    """``prosthand run --sim`` builds its world and detector stage from [sim]: one object on
    the table, and a detector stage that misses everything, give a trial without objects
    when only the detector looks ([models] depth_proposals = false); the depth proposals
    find the object and the trial grasps it."""
    reports = {}
    for proposals in (False, True):
        cfg = tmp_path / f"sim{proposals}.toml"
        cfg.write_text('[sim]\nlayout = "single"\ndetector_miss_p = 1.0\nseed = 2\n'
                       f'[models]\ndepth_proposals = {str(proposals).lower()}\n')
        out = tmp_path / f"rep{proposals}"
        code = main(["run", "--sim", "--fast", "--trials", "1", "--config", str(cfg), "--report", str(out),
                     "--no-plots", "--no-progress"])
        assert code == 0
        reports[proposals] = json.loads((out / "report.json").read_text())
    r = reports[False]
    t = r["trials"][0]
    assert r["seed"] == 2
    assert t["layout"] == "single" and len(t["objects"]) == 1
    assert t["outcome"] == "no_objects" and r["detector"]["runs"] > 0
    t = reports[True]["trials"][0]
    assert t["outcome"] == "grasp_done" and t["success"] and t["intent_correct"], t
    assert r["detector"]["depth_proposals"] is None
    dp = reports[True]["detector"]["depth_proposals"]
    assert dp["proposed"] >= 1 and dp["every"] == 4 and 0 < dp["runs"] <= reports[True]["detector"]["runs"] // 4 + 1


# ---------------------------------------------------------------------------- the pipeline
PIPELINE_ROWS: list[tuple[str, str, Any, Callable[[Pipeline], Any]]] = [
    ("intent", "method", "head-vmc", lambda p: type(p.intent).__name__ == "HeadVmc"),
    ("intent", "method", "hand-vmc", lambda p: type(p.intent).__name__ == "HandVmc"),
    ("intent", "hand_side", "left", lambda p: p.controller.hand_side == "left"),
    ("intent", "goal_commit_frames", 7, lambda p: p.intent.commit.commit_frames == 7),
    ("intent", "goal_commit_posterior", 0.7, lambda p: p.intent.commit.commit_posterior == 0.7),
    ("loop", "margin_ms", 7.0, lambda p: p.monitor.budget_ns == p.loop.period_ns - 7_000_000),
    ("loop", "max_consecutive_misses", 9, lambda p: p.monitor.max_consecutive_misses == 9),
    ("loop", "recover_frames", 11, lambda p: p.monitor.recover_frames == 11),
    ("loop", "rate_hz", 60, lambda p: p.loop.period_ns == round(1e9 / 60)),
    ("models", "detector_rate_hz", 12.5, lambda p: p.detector.period_ns == round(1e9 / 12.5)),
    ("camera", "width", 848, lambda p: p.camera.intrinsics.width == 848 and p.ring.color.shape[2] == 848),
    ("camera", "timeout_s", 2.5, lambda p: p.grabber.timeout_s == 2.5),
    ("control", "force_threshold_n", 3.0, lambda p: p.controller.grip.thresholds_n[4] == 3.0),
    ("control", "hold_s", 1.25, lambda p: p.controller.hold_s == 1.25),
    ("control", "grip_mode", "per_dof", lambda p: p.controller.grip.mode == "per_dof"
     and p.controller.grip.thresholds_n[0] == p.controller.grip.default_n),
    ("control", "grip_force_by_class", {"cup": 5.5}, lambda p: p.controller.grip.grip_target_n("cup") == 5.5
     and p.controller.grip.grip_target_n("pitcher") == p.controller.grip.default_n),
    ("control", "grip_finger_min_n", 1.7, lambda p: p.controller.grip.thresholds_n[0] == 1.7),
    ("control", "squeeze_travel_deg", 7.0, lambda p: math.isclose(p.controller.squeeze_travel, math.radians(7.0))),
    ("control", "squeeze_timeout_s", 0.6, lambda p: p.controller.squeeze_timeout_s == 0.6),
    ("control", "preshape_prior", 0.25, lambda p: p.controller.preshape.prior == 0.25),
    ("control", "handover", "direct", lambda p: p.controller.no_reversal is False),
    ("control", "speed_envelope", 0.4, lambda p: p.controller.envelope.k == 0.4
     and p.controller.preshape.envelope is p.controller.envelope),
    ("control", "dof_speed_deg_s", [100.0, 100.0, 100.0, 100.0, 50.0, 0.0],
     lambda p: np.allclose(np.degrees(p.controller.envelope.v), [100.0] * 4 + [50.0, 0.0])),
    ("control", "semi_fist", [10.0] * 6, lambda p: np.allclose(np.degrees(p.controller.semi_fist), 10.0)),
    ("hand", "id", 7, lambda p: p.rig.link.model.hand_id == 7),
    ("hand", "protocol", "modbus", lambda p: p.rig.link.server.protocol == "modbus"),
    ("hand", "speed", 700, lambda p: p.controller.closing.fast == 700 and set(p.full_speed) == {700}),
    ("hand", "supersede_late_commands", False, lambda p: p.hand_io.supersede is False),
    ("camera", "imu", False, lambda p: p.head is None and p.grabber.head is None and not p.tframe.compensate),
    ("camera", "head_compensation", False, lambda p: p.head is not None and not p.tframe.compensate),
    ("models", "detector_tracker", False, lambda p: p.tframe.tracker is None and p.rig.path.tracker is None),
]


@pytest.mark.parametrize(("section", "key", "value", "check"), PIPELINE_ROWS,
                         ids=[f"{r[0]}.{r[1]}={r[2]}" for r in PIPELINE_ROWS])
def test_each_key_reaches_the_component_that_uses_it(section, key, value, check):
    with _pipeline({section: {key: value}}) as pipe:
        assert check(pipe), (section, key, value)


def test_mtr_gie_keys_reach_the_papers_estimator():
    with _pipeline({"intent": {"method": "mtr-gie", "commit_frames": 17, "min_travel_m": 0.33}}) as pipe:
        assert type(pipe.intent).__name__ == "MtrGie"
        assert pipe.intent.commit.k == 17 and pipe.intent.commit.min_travel_m == 0.33


def test_static_mc_is_no_intent_method_of_a_vision_session():
    with pytest.raises(Exception, match="intent.method = 'static-mc'"), _pipeline({"intent": {"method": "static-mc"}}):
        pass


def test_render_ahead_reaches_the_real_time_sil_camera():
    _, rig = _rig({"loop": {"sim_render_ahead_ms": 12.0}}, fast=False)
    assert rig.ahead_ns == 12_000_000


@pytest.mark.parametrize(("from_target", "mode", "expected"),
                         [(False, "squeeze", [250] * 6), (True, "per_dof", None), (True, "squeeze", None)])
def test_hand_speed_and_force_limit_are_written_to_the_hand(from_target, mode, expected):
    """hand.force_limit is FORCE_SET unless control.force_set_from_target derives it from the
    grip target (control.force_threshold_n through the calibration's force map): every DOF's
    in per_dof mode; in squeeze mode the thumb's, the fingers closing at the touch share
    max(G / 4, control.grip_finger_min_n)."""
    from calib.angle_map import AngleMap
    from rt.control.grip import force_limits_raw

    cfg, rig = _rig({"hand": {"speed": 400, "force_limit": 250},
                     "control": {"force_set_from_target": from_target, "force_threshold_n": 3.0, "grip_mode": mode,
                                 "grip_finger_min_n": 1.1}})
    if expected is None:
        target = np.array([3.0] * 6) if mode == "per_dof" else np.array([1.1] * 4 + [3.0] * 2)
        expected = list(force_limits_raw(AngleMap.load(None), target))
    kept: dict[str, Any] = {}
    rig_open = rig.open

    def open_and_keep() -> None:
        rig_open()
        kept["model"] = rig.link.model  # the emulated hand, whose registers the bus writes

    rig.open = open_and_keep
    opts = RunOptions(sim=True, fast=True, trials=1, progress=False, exit_after_first_command=True)
    Session(cfg, opts, rig=rig).run()
    assert kept["model"].speed_set.tolist() == [400] * 6 and kept["model"].force_set.tolist() == expected


def test_config_show_paper_prints_the_papers_methods_as_a_loadable_file(tmp_path, capsys):
    import tomllib

    from rt.config import PAPER_OVERRIDES

    assert main(["config", "show", "--paper"]) == 0
    text = capsys.readouterr().out
    path = tmp_path / "paper.toml"
    path.write_text(text)
    cfg = load_config(path)
    for section, keys in PAPER_OVERRIDES.items():
        for key, value in keys.items():
            assert getattr(getattr(cfg, section), key) == value, (section, key)
    assert tomllib.loads(text)["intent"]["method"] == "mtr-gie"
    assert "# (default: \"reach-goal\")" in text
    with _pipeline(PAPER_OVERRIDES) as pipe:
        c = pipe.controller
        assert type(pipe.intent).__name__ == "MtrGie" and not c.preshape.enabled and c.lead.lead_s == 0.0
        assert not c.envelope.enabled and not c.no_reversal and not c.closing.enabled
