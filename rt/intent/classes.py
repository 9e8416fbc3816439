"""Object classes a reach-trial file may name (``rt.intent.trials`` rejects any other).

* the detector's classes: the COCO-80 names of ``models_onnx/coco80.txt``;
* the paper's eight objects (``PAPER_OBJECTS``; the SIL's ``rt.sim.objects.OBJECT_CLASSES``);
* the 51 objects of the GRAB dataset (Taheri et al., ECCV 2020; ``GRAB_OBJECTS``), whose
  real reaches ``../shared/data/grab_dev`` holds;
* ``"decoy"``: a placeholder object of an evaluation file (no class of its own).

A typo in a class name (``"cupp"``) is then an error naming the file, line and field
instead of an object nobody can grasp.
"""

from __future__ import annotations

from functools import cache

from rt.perception.models import MODELS_DIR, load_class_names

DECOY = "decoy"
PAPER_OBJECTS = ("apple", "bottle", "bowl", "carrot", "cup", "fork", "mouse", "pitcher")
GRAB_OBJECTS = (
    "airplane", "alarmclock", "apple", "banana", "binoculars", "bowl", "camera", "cubelarge", "cubemedium",
    "cubesmall", "cup", "cylinderlarge", "cylindermedium", "cylindersmall", "doorknob", "duck", "elephant",
    "eyeglasses", "flashlight", "flute", "fryingpan", "gamecontroller", "hammer", "hand", "headphones", "knife",
    "lightbulb", "mouse", "mug", "phone", "piggybank", "pyramidlarge", "pyramidmedium", "pyramidsmall", "scissors",
    "spherelarge", "spheremedium", "spheresmall", "stamp", "stanfordbunny", "stapler", "teapot", "toothbrush",
    "toothpaste", "toruslarge", "torusmedium", "torussmall", "train", "watch", "waterbottle", "wineglass",
)


@cache
def known_classes() -> frozenset[str]:
    """Every class name a trial file may use (see the module docstring)."""
    coco = load_class_names(MODELS_DIR / "coco80.txt")
    return frozenset(coco) | frozenset(PAPER_OBJECTS) | frozenset(GRAB_OBJECTS) | {DECOY}
