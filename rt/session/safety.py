"""report.json ``safety``: what the session measured about its own safety (docs/runtime.md,
"Safety"). The figures come from the hand thread (``rt.runtime.hand_io``: the bus watchdog,
the checks at the write), the command stage (``rt.runtime.safety.CameraHoldMeter``), the
bridge's counters and, when faults were injected (``rt.rigs.faults``), the injectors' own
counts (the ground truth of what was done to the session)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rt.session.pipeline import Pipeline
    from rt.session.session import Session


def _ms(ns: int | None) -> float | None:
    return None if ns is None else round(ns * 1e-6, 3)


def safety_section(session: Session, pipe: Pipeline) -> dict[str, Any]:
    io = pipe.hand_io
    st = io.stats()
    bridge = st.get("bridge", {})
    episodes = list(io.loss_episodes)
    final = episodes[-1] if episodes and episodes[-1]["back_ns"] is None else None
    inj = session.faults
    first_muted = inj.first_muted_ns() if inj is not None else None
    cam = pipe.camera_hold.summary()
    out_of_range = int(io.out_of_range)
    stale = int(io.stale_written)
    accepted = None
    if inj is not None and inj.link is not None:
        accepted = int(inj.link.counts["corrupt_accepted"])
    doc: dict[str, Any] = {
        "bus_lost_ms": round(io.bus_lost_ns * 1e-6, 3),
        # the hand that stayed mute: its first unanswered request -> the safe state declared
        "bus_loss_to_safe_ms": None if final is None else _ms(int(final["declared_ns"]) - int(final["unanswered_ns"])),
        "bus_lost_at_end": final is not None,
        # the same, from the injector's first swallowed request (ground truth of --bus-faults mute-after-s)
        "mute_to_safe_ms": None if final is None or first_muted is None else _ms(int(final["declared_ns"]) - first_muted),
        "bus_losses": int(io.bus_losses),
        # running figures of the hand thread: loss_episodes holds only the first and the latest 50
        "bus_losses_recovered": int(io.losses_recovered),
        "bus_loss_recovered_max_ms": _ms(io.loss_recovered_max_ns) if io.losses_recovered else None,
        "commands_held_while_lost": int(io.held_while_lost),
        **cam,
        "commands_out_of_range": out_of_range,
        "stale_commands": stale,
        "corrupted_replies_accepted": accepted,
        "faults_seen": {
            "bus_timeouts": int(bridge.get("timeouts", 0)),
            "bus_checksum_errors": int(bridge.get("checksum_errors", 0)),
            "bus_retries": int(bridge.get("retries", 0)),
            "bus_failed_transactions": int(bridge.get("errors", st["errors"])),
            "bus_mismatched_replies": int(bridge.get("mismatched", 0)),
            "bus_faults": int(st["faults"]),
            "bus_losses": int(io.bus_losses),
            "hand_faults": int(st["hand_faults"]),
            "camera_errors": int(pipe.grabber.errors),
            "camera_losses": int(cam["camera_losses"]),
            "frames_without_new_camera_frame": int(pipe.no_frame),
            "detector_errors": int(pipe.detector.errors),
            "injected": None if inj is None else inj.summary(),
        },
    }
    doc["ok"] = bool(out_of_range == 0 and stale == 0 and not accepted and cam["commands_during_camera_loss"] == 0)
    return doc
