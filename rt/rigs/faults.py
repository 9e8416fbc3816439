"""Fault injection on any rig: the hand link, the camera and the detector stage.

``prosthand run`` / ``profile`` / ``bench paper`` take three flags (docs/runtime.md, "Faults"):

- ``--bus-faults corrupt=P,drop=P,latency-ms=X,mute-after-s=T`` wraps the link the
  ``InspireHand`` client talks through (``InspireHand.link``: the serial or CAN transport),
  host side, so it works the same for the SIL's emulated hand, an external emulator and a
  real hand. Per request attempt: ``drop`` = the request reaches the hand (a write takes
  effect) but its reply is lost (the client times out); ``corrupt`` = one byte of the reply's
  wire frame is XORed with a random non-zero mask and the bytes go through the link's own
  streaming parser (``firmware_bridge.codec``), whose checksum / CRC rejects them (a
  single-byte error is always detected by the native sum and by CRC16; on CAN, whose
  controller drops a frame with a bad CRC, the reply is lost); ``latency-ms`` = every reply
  comes X ms later (later than the timeout: a timeout); ``mute-after-s`` = from T s after the
  session's loop started, no request gets through and nothing answers (a cut cable or a
  hung hand).
- ``--camera-faults drop=P,blackout-after-s=T,blackout-s=D[,blackout-every-s=E]`` wraps the
  rig's camera source: a dropped frame never arrives (the frame index is decided, seeded,
  so the same frames drop in every run of a seed); a blackout delivers nothing for D s
  from T s after the loop started (every E s when given): reads time out.
- ``--detector-faults error=P,stall-ms=X[,stall-p=Q]`` wraps the rig's ``detect``: a run
  raises ``RuntimeError`` with probability P; a run stalls X ms (with probability Q, default 1).

Deterministic for a seed (``--seed``): each injector draws from its own
``numpy.random.Generator`` seeded with (seed, injector). With ``--fast`` (lockstep on a
simulated clock) a fault costs no simulated time: the bus cycle and the camera read run
inside the frame, where nothing may wait, so a dropped or corrupted reply fails its attempt
at once (the client retries), a blackout read fails at once, and ``latency-ms`` only matters
where it exceeds the timeout; ``stall-ms`` is refused with ``--fast`` (a stall inside a lockstep
frame would be a loop stall: use ``--inject-stall-ms``). On the real clock every wait is real:
a lost reply costs the client its full ``hand.timeout_s``.

Timing origin: faults are armed (``FaultInjector.arm``) when the session's loop starts
(after start-up, self-test and warm-up), so ``mute-after-s`` and ``blackout-after-s`` count
from there and start-up is never faulted.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rt.camera.base import CameraSource, Frame
from rt.errors import CameraError, ProsthandError

TAINTED_HELD = 256  # FaultyLink.tainted: corrupted read payloads held (the last ones)

# ----------------------------------------------------------------------------- specs


@dataclass(frozen=True)
class BusFaults:
    corrupt: float = 0.0
    drop: float = 0.0
    latency_ms: float = 0.0
    mute_after_s: float | None = None

    @property
    def any(self) -> bool:
        return bool(self.corrupt or self.drop or self.latency_ms or self.mute_after_s is not None)


@dataclass(frozen=True)
class CameraFaults:
    drop: float = 0.0
    blackout_after_s: float | None = None
    blackout_s: float = 0.0
    blackout_every_s: float | None = None

    @property
    def any(self) -> bool:
        return bool(self.drop or (self.blackout_after_s is not None and self.blackout_s > 0))


@dataclass(frozen=True)
class DetectorFaults:
    error: float = 0.0
    stall_ms: float = 0.0
    stall_p: float = 1.0

    @property
    def any(self) -> bool:
        return bool(self.error or self.stall_ms)


@dataclass(frozen=True)
class FaultPlan:
    """What to inject (picklable: ``bench paper`` sends it to its worker processes)."""

    bus: BusFaults = field(default_factory=BusFaults)
    camera: CameraFaults = field(default_factory=CameraFaults)
    detector: DetectorFaults = field(default_factory=DetectorFaults)

    @property
    def any(self) -> bool:
        return self.bus.any or self.camera.any or self.detector.any

    def describe(self) -> str:
        parts = []
        for name, spec in (("bus", self.bus), ("camera", self.camera), ("detector", self.detector)):
            if spec.any:
                kv = ", ".join(f"{k.replace('_', '-')}={v:g}" for k, v in spec.__dict__.items()
                               if v is not None and v != 0 and not (k == "stall_p" and v == 1.0))
                parts.append(f"{name}: {kv}")
        return "; ".join(parts) if parts else "none"

    def to_dict(self) -> dict[str, Any]:
        return {"bus": dict(self.bus.__dict__), "camera": dict(self.camera.__dict__),
                "detector": dict(self.detector.__dict__)}


def _prob(flag: str, key: str, v: float, upper_open: bool = False) -> float:
    if not (0.0 <= v < 1.0 if upper_open else 0.0 <= v <= 1.0):
        rng = "0 <= P < 1" if upper_open else "0..1"
        raise ProsthandError(f"{flag}: {key}={v:g} is outside {rng}")
    return v


def _positive(flag: str, key: str, v: float, allow_zero: bool = True, upper: float = 3600.0 * 24) -> float:
    if not (v >= 0.0 if allow_zero else v > 0.0) or v > upper:
        raise ProsthandError(f"{flag}: {key}={v:g} must be {'>= 0' if allow_zero else '> 0'} and <= {upper:g}")
    return v


def _parse_kv(flag: str, text: str, keys: tuple[str, ...]) -> dict[str, float]:
    out: dict[str, float] = {}
    if not text or not text.strip():
        raise ProsthandError(f"{flag}: empty; give KEY=VALUE[,KEY=VALUE...] with keys {', '.join(keys)}")
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if "=" not in part:
            raise ProsthandError(f"{flag}: {part!r} is not KEY=VALUE (keys: {', '.join(keys)})")
        k, v = (s.strip() for s in part.split("=", 1))
        if k not in keys:
            raise ProsthandError(f"{flag}: unknown key {k!r} (keys: {', '.join(keys)})")
        if k in out:
            raise ProsthandError(f"{flag}: {k} given twice")
        try:
            x = float(v)
        except ValueError:
            raise ProsthandError(f"{flag}: {k}={v!r} is not a number") from None
        if not np.isfinite(x):
            raise ProsthandError(f"{flag}: {k}={v!r} is not a finite number")
        out[k] = x
    return out


def parse_bus_faults(text: str, flag: str = "--bus-faults") -> BusFaults:
    kv = _parse_kv(flag, text, ("corrupt", "drop", "latency-ms", "mute-after-s"))
    corrupt = _prob(flag, "corrupt", kv.get("corrupt", 0.0), upper_open=True)
    drop = _prob(flag, "drop", kv.get("drop", 0.0), upper_open=True)
    if corrupt + drop >= 1.0:
        raise ProsthandError(f"{flag}: corrupt + drop = {corrupt + drop:g}: must be < 1 (no reply would ever arrive)")
    mute = kv.get("mute-after-s")
    return BusFaults(corrupt=corrupt, drop=drop,
                     latency_ms=_positive(flag, "latency-ms", kv.get("latency-ms", 0.0), upper=60_000.0),
                     mute_after_s=None if mute is None else _positive(flag, "mute-after-s", mute))


def parse_camera_faults(text: str, flag: str = "--camera-faults") -> CameraFaults:
    kv = _parse_kv(flag, text, ("drop", "blackout-after-s", "blackout-s", "blackout-every-s"))
    after = kv.get("blackout-after-s")
    dur = kv.get("blackout-s", 0.0)
    every = kv.get("blackout-every-s")
    if (after is None) != ("blackout-s" not in kv):
        raise ProsthandError(f"{flag}: a blackout needs both blackout-after-s=T and blackout-s=D")
    if every is not None and after is None:
        raise ProsthandError(f"{flag}: blackout-every-s needs blackout-after-s and blackout-s")
    if after is not None:
        _positive(flag, "blackout-after-s", after)
        _positive(flag, "blackout-s", dur, allow_zero=False)
    if every is not None:
        _positive(flag, "blackout-every-s", every, allow_zero=False)
        if every <= dur:
            raise ProsthandError(f"{flag}: blackout-every-s={every:g} must be longer than blackout-s={dur:g}")
    return CameraFaults(drop=_prob(flag, "drop", kv.get("drop", 0.0), upper_open=True), blackout_after_s=after,
                        blackout_s=dur, blackout_every_s=every)


def parse_detector_faults(text: str, flag: str = "--detector-faults") -> DetectorFaults:
    kv = _parse_kv(flag, text, ("error", "stall-ms", "stall-p"))
    if "stall-p" in kv and "stall-ms" not in kv:
        raise ProsthandError(f"{flag}: stall-p needs stall-ms")
    return DetectorFaults(error=_prob(flag, "error", kv.get("error", 0.0)),
                          stall_ms=_positive(flag, "stall-ms", kv.get("stall-ms", 0.0), upper=60_000.0),
                          stall_p=_prob(flag, "stall-p", kv.get("stall-p", 1.0)))


def plan_from_flags(bus: str | None, camera: str | None, detector: str | None, fast: bool = False) -> FaultPlan | None:
    """The ``FaultPlan`` of a command's three flags (None when none is given)."""
    if bus is None and camera is None and detector is None:
        return None
    plan = FaultPlan(bus=parse_bus_faults(bus) if bus is not None else BusFaults(),
                     camera=parse_camera_faults(camera) if camera is not None else CameraFaults(),
                     detector=parse_detector_faults(detector) if detector is not None else DetectorFaults())
    if fast and plan.detector.stall_ms:
        raise ProsthandError("--detector-faults stall-ms: needs the real clock (the detector's own thread); with "
                             "--fast the detector runs inside the lockstep frame, where a stall is a loop stall "
                             "(use --inject-stall-ms STAGE for that)")
    return plan


# ----------------------------------------------------------------------------- waits


def _now_ns(clock: Any) -> int:
    return int(clock.now_ns())


def _wait_real_s(clock: Any, seconds: float) -> None:
    """Real clock: sleep; simulated clock: a fault costs no simulated time (module docstring)."""
    if seconds > 0 and not clock.simulated:
        time.sleep(seconds)


# ----------------------------------------------------------------------------- bus


class FaultyLink:
    """A hand link (``firmware_bridge.transport``: ``transact(req, timeout_s) -> Reply``) with
    faults, in front of the real one. See the module docstring for each fault."""

    def __init__(self, inner: Any, faults: BusFaults, clock: Any, seed: int, injector: FaultInjector | None = None) -> None:
        self.inner = inner
        self.faults = faults
        self.clock = clock
        self.rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0xB05])
        self.injector = injector
        self.codec = getattr(inner, "codec", None)
        # the link's own streaming parser: corrupted bytes meet the checksum the bridge uses
        parser = getattr(inner, "parser", None)
        if parser is None and self.codec is not None:
            parser = self.codec.reply_parser()
        self.parser = parser
        self.counts = {"attempts": 0, "dropped": 0, "corrupted": 0, "corrupt_rejected": 0, "corrupt_accepted": 0,
                       "delayed": 0, "late": 0, "muted": 0}
        self.first_muted_ns: int | None = None
        # payloads a corrupted reply would have carried: the last TAINTED_HELD (a soak of hours
        # must not grow memory with them; the counts above keep the totals)
        self.tainted: deque[bytes] = deque(maxlen=TAINTED_HELD)

    # the client reads these for its stats
    @property
    def checksum_errors(self) -> int:
        own = getattr(self.parser, "bad_frames", 0) if self.parser is not getattr(self.inner, "parser", None) else 0
        return int(self.inner.checksum_errors) + int(own)

    @property
    def mismatched(self) -> int:
        return int(self.inner.mismatched)

    @property
    def stale_bytes(self) -> int:
        return int(self.inner.stale_bytes)

    def describe(self) -> str:
        return f"{self.inner.describe()} (fault-injecting link)"

    def close(self) -> None:
        self.inner.close()

    def _muted(self, now_ns: int) -> bool:
        inj = self.injector
        if self.faults.mute_after_s is None or inj is None or inj.armed_ns is None:
            return False
        return now_ns - inj.armed_ns >= int(self.faults.mute_after_s * 1e9)

    def _armed(self) -> bool:
        return self.injector is None or self.injector.armed_ns is not None

    def _timeout(self, req: Any, timeout_s: float, t0: float, why: str) -> Exception:
        from firmware_bridge.errors import HandTimeoutError

        _wait_real_s(self.clock, timeout_s - (time.perf_counter() - t0))
        return HandTimeoutError(f"no reply from hand id {req.hand_id} on {self.inner.describe()} within "
                                f"{timeout_s:g} s (injected: {why})")

    def transact(self, req: Any, timeout_s: float) -> Any:
        if not self._armed():
            return self.inner.transact(req, timeout_s)
        t0 = time.perf_counter()
        now = _now_ns(self.clock)
        c = self.counts
        c["attempts"] += 1
        f = self.faults
        if self._muted(now):
            c["muted"] += 1
            if self.first_muted_ns is None:
                self.first_muted_ns = now
            raise self._timeout(req, timeout_s, t0, "mute hand")
        u = float(self.rng.random())
        rep = self.inner.transact(req, timeout_s)
        if u < f.drop:
            c["dropped"] += 1
            raise self._timeout(req, timeout_s, t0, "reply dropped")
        if u < f.drop + f.corrupt:
            c["corrupted"] += 1
            got = self._corrupt(req, rep)
            if got is None:
                c["corrupt_rejected"] += 1
                raise self._timeout(req, timeout_s, t0, "corrupted reply rejected by the checksum")
            c["corrupt_accepted"] += 1  # never expected: a single-byte error always fails sum8 / CRC16
            rep = got
        if f.latency_ms > 0:
            elapsed = time.perf_counter() - t0
            if elapsed + f.latency_ms * 1e-3 > timeout_s:
                c["late"] += 1
                raise self._timeout(req, timeout_s, t0, f"reply {f.latency_ms:g} ms late")
            c["delayed"] += 1
            _wait_real_s(self.clock, f.latency_ms * 1e-3)
        return rep

    def _corrupt(self, req: Any, rep: Any) -> Any:
        """The reply's wire bytes with one byte XORed by a non-zero mask, through the link's
        parser: the matching reply it accepts (None: rejected, as the checksum must)."""
        if self.codec is None or self.parser is None:
            return None  # CAN: the controller drops a frame whose CRC fails: the reply is lost
        wire = bytearray(self.codec.encode_reply(req, rep.data if req.op == "read" else None, ok=rep.ok))
        i = int(self.rng.integers(0, len(wire)))
        wire[i] ^= int(self.rng.integers(1, 256))
        native = self.codec.name == "native"
        at, end = (7, len(wire) - 1) if native else (3, len(wire) - 2)
        if req.op == "read" and at <= i < end:
            # the payload (memory order) this reply would carry if the checksum let it through
            body = bytes(wire[at:end])
            if not native:
                from firmware_bridge.codec import registers_to_mem

                body = registers_to_mem(body)
            self.tainted.append(body[: len(rep.data)])
        accepted = None
        for frame in self.parser.feed(bytes(wire)):
            if self.codec.matches(req, frame):
                accepted = frame
        return accepted

    def summary(self) -> dict[str, Any]:
        return dict(self.counts)


# ----------------------------------------------------------------------------- camera


class FaultyCamera(CameraSource):
    """A ``CameraSource`` with dropped frames and blackouts (module docstring). Every other
    attribute (intrinsics, the SIL camera's grid, ...) is the wrapped source's."""

    def __init__(self, inner: Any, faults: CameraFaults, clock: Any, seed: int,
                 injector: FaultInjector | None = None) -> None:
        self.inner = inner
        self.faults = faults
        self.clock = clock
        self.seed = int(seed) & 0xFFFFFFFF
        self.injector = injector
        self.counts = {"reads": 0, "dropped": 0, "blackout_reads": 0, "blackouts": 0}
        self._in_blackout = False
        self.blackout_starts_s: list[float] = []

    def __getattr__(self, name: str) -> Any:
        inner = self.__dict__.get("inner")
        if inner is None:
            raise AttributeError(name)
        return getattr(inner, name)

    def open(self) -> None:
        self.inner.open()

    def close(self) -> None:
        self.inner.close()

    def _dropped(self, index: int) -> bool:
        p = self.faults.drop
        return p > 0 and float(np.random.default_rng([self.seed, 0xCA3, int(index) & 0xFFFFFFFF]).random()) < p

    def blackout_left_s(self, now_ns: int) -> float:
        """Seconds left of the blackout in progress at ``now_ns`` (0: none)."""
        f = self.faults
        inj = self.injector
        if f.blackout_after_s is None or inj is None or inj.armed_ns is None:
            return 0.0
        t = (now_ns - inj.armed_ns) * 1e-9 - f.blackout_after_s
        if t < 0:
            return 0.0
        if f.blackout_every_s is not None:
            t = t % f.blackout_every_s
        return max(0.0, f.blackout_s - t)

    def read(self, timeout_s: float = 1.0) -> Frame:
        c = self.counts
        c["reads"] += 1
        clock = self.clock
        left = self.blackout_left_s(_now_ns(clock))
        if left > 0:
            if not self._in_blackout:
                self._in_blackout = True
                c["blackouts"] += 1
                inj = self.injector
                self.blackout_starts_s.append(round((_now_ns(clock) - (inj.armed_ns if inj else 0)) * 1e-9, 4))
            c["blackout_reads"] += 1
            if clock.simulated or left >= timeout_s:
                _wait_real_s(clock, timeout_s)
                raise CameraError(f"no frame within {timeout_s:g} s (injected camera blackout)")
            _wait_real_s(clock, left)
            timeout_s -= left
        self._in_blackout = False
        for _ in range(64):
            frame = self.inner.read(timeout_s)
            if not self._dropped(frame.index):
                return frame
            c["dropped"] += 1
            if clock.simulated:  # lockstep: never wait inside a stage for the next frame
                raise CameraError(f"frame {frame.index} dropped (injected)")
        raise CameraError("64 frames in a row dropped (injected)")

    def summary(self) -> dict[str, Any]:
        return {**self.counts, "blackout_starts_s": list(self.blackout_starts_s[:100])}


# ----------------------------------------------------------------------------- detector


class FaultyDetect:
    """The rig's ``detect(frame)`` with injected errors and stalls (module docstring)."""

    def __init__(self, fn: Any, faults: DetectorFaults, clock: Any, seed: int,
                 injector: FaultInjector | None = None) -> None:
        self.fn = fn
        self.faults = faults
        self.clock = clock
        self.rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0xDE7])
        self.injector = injector
        self.counts = {"runs": 0, "errors": 0, "stalls": 0}

    def __call__(self, frame: Frame) -> Any:
        inj = self.injector
        if inj is not None and inj.armed_ns is None:
            return self.fn(frame)
        c = self.counts
        c["runs"] += 1
        f = self.faults
        u_err, u_stall = (float(x) for x in self.rng.random(2))
        if f.stall_ms > 0 and u_stall < f.stall_p:
            c["stalls"] += 1
            _wait_real_s(self.clock, f.stall_ms * 1e-3)
        if u_err < f.error:
            c["errors"] += 1
            raise RuntimeError(f"injected detector fault (run {c['runs']})")
        return self.fn(frame)


# ----------------------------------------------------------------------------- injector


class FaultInjector:
    """A session's faults: ``install(rig)`` after ``rig.open()`` (before the pipeline is
    built) wraps the hand link, the camera and ``detect``; ``arm(now_ns)`` when the loop
    starts turns them on; ``summary()`` is report.json ``safety.faults_seen.injected``."""

    def __init__(self, plan: FaultPlan, clock: Any, seed: int) -> None:
        self.plan = plan
        self.clock = clock
        self.seed = int(seed)
        self.armed_ns: int | None = None
        self.link: FaultyLink | None = None
        self.camera: FaultyCamera | None = None
        self.detect: FaultyDetect | None = None

    def install(self, rig: Any) -> None:
        p = self.plan
        if p.bus.any:
            hand = rig.hand
            if not hasattr(hand, "link"):
                raise ProsthandError("--bus-faults: this rig's hand has no link to wrap")
            self.link = FaultyLink(hand.link, p.bus, self.clock, self.seed, self)
            hand.link = self.link
        if p.camera.any:
            self.camera = FaultyCamera(rig.camera, p.camera, self.clock, self.seed, self)
            rig.camera = self.camera
        if p.detector.any:
            self.detect = FaultyDetect(rig.detect, p.detector, self.clock, self.seed, self)
            rig.detect = self.detect  # the instance attribute shadows the method: the detector thread runs this

    def arm(self, now_ns: int) -> None:
        if self.armed_ns is None:
            self.armed_ns = int(now_ns)

    def first_muted_ns(self) -> int | None:
        return None if self.link is None else self.link.first_muted_ns

    def summary(self) -> dict[str, Any]:
        return {
            "plan": self.plan.describe(),
            "bus": None if self.link is None else self.link.summary(),
            "camera": None if self.camera is None else self.camera.summary(),
            "detector": None if self.detect is None else dict(self.detect.counts),
        }
