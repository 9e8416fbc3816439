"""Grasping-intent estimation: reach-goal (the default), MTR-GIE (paper eq. 5-9) and the
Head-VMC / Hand-VMC baselines.

``make_estimator(method, cfg_intent)`` builds one from the [intent] config section.
See ``docs/intent.md``.
"""

from __future__ import annotations

from rt.intent.base import IntentEstimate, IntentEstimator, SceneObject
from rt.intent.baselines import HandVmc, HeadVmc
from rt.intent.commit import CommitRule
from rt.intent.mtr_gie import MtrGie
from rt.intent.reach_goal import ReachGoal

METHODS = ("reach-goal", "mtr-gie", "head-vmc", "hand-vmc")
DEFAULT_METHOD = "reach-goal"


def make_estimator(method: str, cfg_intent) -> IntentEstimator:  # noqa: ANN001 - config Section
    """An estimator for ``method`` (reach-goal | mtr-gie | head-vmc | hand-vmc) configured from [intent]."""
    if method == "reach-goal":
        return ReachGoal.from_config(cfg_intent)
    if method == "mtr-gie":
        return MtrGie.from_config(cfg_intent)
    if method == "head-vmc":
        return HeadVmc.from_config(cfg_intent)
    if method == "hand-vmc":
        return HandVmc.from_config(cfg_intent)
    if method == "static-mc":
        raise ValueError("static-mc has no intent estimate (no vision); it is a controller: rt.control.static_mc")
    raise ValueError(f"unknown intent method {method!r} (known: {', '.join(METHODS)})")


__all__ = [
    "DEFAULT_METHOD",
    "METHODS",
    "CommitRule",
    "HandVmc",
    "HeadVmc",
    "IntentEstimate",
    "IntentEstimator",
    "MtrGie",
    "ReachGoal",
    "SceneObject",
    "make_estimator",
]
