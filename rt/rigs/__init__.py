"""Rigs: what a session runs on (``base.Rig``): the SIL world (``sil.SilRig``) or real
hardware (``hardware.HardwareRig``). ``rig_for(cfg, ...)`` picks one from the command's
choices (``--sim`` / ``--fast``, ``--recording``, the configured hand)."""

from __future__ import annotations

from typing import Any

from rt.errors import ProsthandError
from rt.rigs.base import FoundObject, GraspVerdict, Rig, RigInfo, TrialScene

__all__ = ["FoundObject", "GraspVerdict", "Rig", "RigInfo", "TrialScene", "rig_for"]


def rig_for(cfg: Any, *, sim: bool, fast: bool, rate_hz: int, seed: int, layout: str | None = None,
            recording: str | None = None, hand_port: bool = False) -> Rig:
    """``SilRig`` when ``sim`` (``fast``: lockstep on a simulated clock; ``hand_port``: drive the
    hand on ``[hand] port`` when one is set, instead of the SIL's own emulator), else
    ``HardwareRig`` on the configured camera and hand, or on ``recording``."""
    if sim:
        from rt.rigs.sil import SilRig

        return SilRig(cfg, fast=fast, rate_hz=rate_hz, seed=seed, layout=layout,
                      hand_port=cfg.hand.port if hand_port and cfg.hand.port else None)
    if fast:
        raise ProsthandError("--fast runs the SIL world faster than real time: it needs --sim")
    from rt.rigs.hardware import HardwareRig

    return HardwareRig(cfg, rate_hz=rate_hz, recording=recording)
