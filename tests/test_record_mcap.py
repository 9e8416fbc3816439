"""`prosthand run --record FILE.mcap`: a 3-trial --fast SIL session written through the
recorder listener, read back with the reference `mcap` reader (CRCs checked), every channel
of rt.record.channels present with Foxglove's schemas and messages in log-time order; the
file replays through `profile --recording` (the real-camera path)."""

from __future__ import annotations

import importlib
import json
from collections import Counter

import numpy as np
import pytest

from rt.cli import main
from rt.record.channels import CHANNELS, TOPICS

pytest.importorskip("mcap", reason="mcap is a project dependency (pyproject.toml); CI installs it")


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    out = tmp_path_factory.mktemp("mcap")
    path = out / "session.mcap"
    # one stalled frame in 120 (loop clock): the deadline monitor's degrade / recover events
    code = main(["run", "--sim", "--fast", "--trials", "3", "--seed", "3", "--record", str(path),
                 "--report", str(out / "report"), "--no-progress", "--no-plots",
                 "--inject-stall-ms", "50", "--every", "120"])
    assert code == 0
    report = json.loads((out / "report" / "report.json").read_text())
    return path, report, _read(path)


def _decode(schema, data: bytes):
    if schema.encoding == "protobuf":
        name = schema.name.split(".")[1]
        mod = importlib.import_module(f"foxglove_schemas_protobuf.{name}_pb2")
        return getattr(mod, name).FromString(data)
    assert schema.encoding == "jsonschema"
    return json.loads(data)


def _read(path):
    from mcap.reader import make_reader

    msgs: dict[str, list] = {}
    log_times = []
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
        counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
        for schema, channel, message in reader.iter_messages(log_time_order=False):  # file order
            log_times.append(message.log_time)
            msgs.setdefault(channel.topic, []).append((message, _decode(schema, message.data)))
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    return {"schemas": schemas, "counts": counts, "msgs": msgs, "log_times": np.array(log_times),
            "metadata": metadata}


def test_every_channel_with_foxglove_schemas_in_log_time_order(session):
    _, report, f = session
    assert set(TOPICS) <= set(f["schemas"])
    for ch in CHANNELS:
        assert f["schemas"][ch.topic].name == ch.schema, ch.topic
        assert f["counts"].get(ch.topic, 0) > 0, f"no message on {ch.topic}"
    assert np.all(np.diff(f["log_times"]) >= 0)  # the file is in log-time order as written
    lt = f["log_times"]
    assert lt[0] > 1.6e18  # Unix-epoch ns (Foxglove shows dates)
    # the report's recording section says what the file holds
    rec = report["recording"]
    assert rec["format"] == "mcap" and rec["finished"] is True
    assert rec["messages_by_channel"] == {t: n for t, n in f["counts"].items()}
    assert rec["messages"] == len(lt) and rec["bytes"] == session[0].stat().st_size
    assert rec["dropped"] == 0 and rec["errors"] == []  # a 32768-item queue holds a whole 3-trial session
    assert rec["images"] == f["counts"]["/camera/color"] == f["counts"]["/camera/depth"]
    assert rec["mb_per_min"] > 0 and rec["span_s"] > 10
    assert "notify" in report["latency"]["per_stage"]  # the recorder's cost per frame is measured


def test_camera_channels_pair_and_carry_the_calibration(session):
    _, _, f = session
    m = f["msgs"]
    meta = f["metadata"]["prosthand"]
    intr = json.loads(meta["intrinsics"])
    assert json.loads(meta["depth_scale"]) == intr["depth_scale"] and meta["kind"] == "session"
    color = {(c.timestamp.seconds, c.timestamp.nanos): c for _, c in m["/camera/color"]}
    depth = {(d.timestamp.seconds, d.timestamp.nanos): d for _, d in m["/camera/depth"]}
    assert color.keys() == depth.keys()
    cal = m["/camera/calibration"][0][1]
    assert (cal.width, cal.height) == (intr["width"], intr["height"])
    assert list(cal.K) == [intr["fx"], 0.0, intr["ppx"], 0.0, intr["fy"], intr["ppy"], 0.0, 0.0, 1.0]
    _, c0 = m["/camera/color"][0]
    assert c0.format == "jpeg" and c0.data[:2] == b"\xff\xd8" and c0.frame_id == "camera"
    _, d0 = m["/camera/depth"][0]
    assert d0.encoding == "16UC1" and len(d0.data) == d0.step * d0.height == 2 * cal.width * cal.height
    assert (np.frombuffer(d0.data, "<u2") > 0).mean() > 0.5  # a rendered table scene, not zeros
    tf = m["/tf"][0][1].transforms[0]
    assert (tf.parent_frame_id, tf.child_frame_id) == ("world", "camera")


def test_what_the_controller_saw_and_decided(session):
    _, report, f = session
    m = f["msgs"]
    trials = [d for _, d in m["/trials"]]
    assert [(t["event"], t["index"]) for t in trials] == [("begin", 0), ("end", 0), ("begin", 1), ("end", 1),
                                                          ("begin", 2), ("end", 2)]
    ends = [t for t in trials if t["event"] == "end"]
    assert [t["decided"] for t in ends] == [t["decided"] for t in report["trials"]]
    # detections: 2D boxes inside the image, with classes; objects with 3D centres and sizes
    w, h = m["/camera/calibration"][0][1].width, m["/camera/calibration"][0][1].height
    det = [d for _, d in m["/detections/objects"] if d["objects"]]
    assert det
    for d in det:
        for o in d["objects"]:
            x1, y1, x2, y2 = o["box_px"]
            assert 0 <= x1 < x2 <= w and 0 <= y1 < y2 <= h and o["class"] and 0 < o["score"] <= 1
            assert len(o["xyz_m"]) == 3 and min(o["size_m"]) > 0
    ann = [a for _, a in m["/detections"] if a.points]
    assert all(len(a.points) == len(a.texts) for a in ann) and ann[0].points[0].type == 2  # LINE_LOOP
    objs = [d for _, d in m["/objects"]]
    assert any(d["reset"] for d in objs) and all(len(o["xyz_m"]) == 3 for d in objs for o in d["objects"])
    scene = [u for _, u in m["/scene/objects"] if u.entities]
    assert scene and all(len(e.cubes) == 1 and e.frame_id == "camera" for u in scene for e in u.entities)
    # the wrist track and the estimator's line
    wrist = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for _, p in m["/wrist"]])
    assert len(wrist) > 100 and np.all(np.isfinite(wrist))
    assert sum(len(e.lines[0].points) for _, u in m["/scene/wrist_path"] for e in u.entities) > 50
    intent = [d for _, d in m["/intent"]]
    committed = {d["committed_class"] for d in intent if d["committed"]}
    decided = {t["decided"] for t in report["trials"] if t["decided"]}
    # a depth proposal ("object") may be committed and named by a later detection
    assert committed - {"object"} <= decided and (decided <= committed or "object" in committed)
    assert any(d["valid_line"] and len(d["line_dir"]) == 3 for d in intent)
    assert {"running", "committed_t_s", "scores", "reason"} <= set(intent[0])
    # the library entry and D; commanded and read-back angles, forces, controller state
    lib = [d for _, d in m["/library"]]
    assert len(lib) >= 3 and {d["target_id"] for d in lib} >= {d["committed"] for d in intent if d["committed"]}
    ctrl = [d for _, d in m["/control"]]
    states = Counter(d["state"] for d in ctrl)
    assert {"INTENT", "GRASPING"} <= set(states)
    grasp = [d for d in ctrl if d["state"] == "GRASPING"]
    assert all(len(d["angles_rad"]) == 6 and len(d["command_rad"]) == 6 and len(d["forces_n"]) == 6 for d in ctrl)
    assert any(d["d_m"] is not None and d["gesture_rad"] is not None for d in grasp)
    assert max(max(d["forces_n"]) for d in ctrl) > 0  # the grip closed on the objects
    # deadline-monitor events, trial boundaries (and the level they set, in /control)
    names = Counter(e.name for _, e in m["/events"])
    assert names["degrade.skip_optional"] >= 1 and names["degrade.recover"] >= 1
    assert names["trial.reach"] == 3 and names["trial.grasped"] >= 1
    assert {e.level for _, e in m["/events"] if e.name.startswith("degrade.skip")} == {3}  # WARNING
    assert json.loads(next(e.message for _, e in m["/events"] if e.name == "trial.reach"))["trial"] == 0


def test_the_recording_replays_through_profile(session, capsys):
    path, _, _ = session
    code = main(["profile", "--recording", str(path), "--frames", "40", "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert doc["source"] == f"recording:{path}" and doc["frames"] >= 35
    assert doc["detector"]["runs"] >= 1 and doc["detector"]["simulated"] is False  # the real ONNX detector ran on it


def test_profile_record_writes_a_recording(tmp_path, capsys):
    path = tmp_path / "p.mcap"
    assert main(["profile", "--sim", "--frames", "30", "--record", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out.splitlines()[-1])
    rec = doc["recording"]
    assert rec["file"] == str(path) and rec["finished"] and rec["messages_by_channel"]["/control"] > 0
    assert "notify" in doc["per_stage"]


def test_bad_record_paths_are_one_line(tmp_path, capsys):
    assert main(["run", "--sim", "--fast", "--trials", "1", "--record", str(tmp_path / "x.txt")]) == 1
    err = capsys.readouterr().err.strip()
    assert "must end in .mcap" in err and err.count("\n") == 0
    (tmp_path / "d.mcap").mkdir()
    assert main(["run", "--sim", "--fast", "--trials", "1", "--record", str(tmp_path / "d.mcap")]) == 1
    assert "is a folder" in capsys.readouterr().err
    assert main(["run", "--sim", "--fast", "--trials", "1", "--record", str(tmp_path / "y.mcap"),
                 "--record-image-hz", "-1"]) == 1
    assert "--record-image-hz -1" in capsys.readouterr().err and not (tmp_path / "y.mcap").exists()
    old = tmp_path / "old.mcap"
    old.write_bytes(b"an earlier recording")
    assert main(["run", "--sim", "--fast", "--trials", "1", "--record", str(old)]) == 1
    assert "never overwritten" in capsys.readouterr().err and old.read_bytes() == b"an earlier recording"
    # a session that fails before it starts leaves no empty recording behind
    assert main(["run", "--sim", "--fast", "--trials", "1", "--inject-stall-ms", "5", "--inject-stage", "nosuch",
                 "--record", str(tmp_path / "z.mcap")]) == 1
    assert "'nosuch': not a stage" in capsys.readouterr().err and not (tmp_path / "z.mcap").exists()
