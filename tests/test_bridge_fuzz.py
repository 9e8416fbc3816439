"""The codec fuzzer (tools/fuzz_codec.py) on a small count, its oracle, and what it found
(Modbus slave addresses); property tests (hypothesis) of the codec round trips."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_bridge.codec import ModbusCodec, NativeCodec, NativeParser, Reply, Request, get_codec
from firmware_bridge.errors import ProtocolError
from tools import fuzz_codec


def test_a_small_fuzz_run_is_clean_and_reproducible():
    a = fuzz_codec.run(4000, seed=11, client_frames=200)
    assert a["frames"] >= 4000
    assert a["exceptions"] == a["accepted_invalid"] == a["missed_clean"] == 0, a["examples"]
    assert set(a["per_target"]) == {"native-request", "native-reply", "modbus-request", "modbus-reply",
                                    "client-native", "client-modbus"}
    b = fuzz_codec.run(4000, seed=11, client_frames=0)
    c = fuzz_codec.run(4000, seed=11, client_frames=0)
    assert b["per_target"] == c["per_target"]


def test_the_oracle_catches_a_parser_that_accepts_what_is_not_in_the_stream(monkeypatch):
    class Lenient(NativeParser):
        def feed(self, data):  # noqa: ANN001
            out = super().feed(data)
            return out + [Reply("read", 1, 1546, b"\x00" * 12, True, 12)] if data else out

    monkeypatch.setattr(NativeCodec, "reply_parser", staticmethod(lambda: Lenient(reply=True)))
    res = fuzz_codec.Result()
    fuzz_codec.fuzz_parser("native-reply", NativeCodec, True, 300, random.Random(1), res)
    assert res.accepted_invalid > 0 and res.examples


def test_the_oracle_catches_a_parser_that_drops_clean_frames(monkeypatch):
    monkeypatch.setattr(NativeParser, "_decode", lambda self, body: None)
    res = fuzz_codec.Result()
    fuzz_codec.fuzz_parser("native-request", NativeCodec, False, 300, random.Random(2), res)
    assert res.missed_clean > 0


def test_cli_json(capsys):
    import json

    assert fuzz_codec.main(["--frames", "800", "--seed", "3", "--client-frames", "20", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"frames", "exceptions", "accepted_invalid", "frames_per_s"} <= set(out)


def test_modbus_refuses_slave_addresses_outside_1_to_247():
    """Found by the fuzzer: id 254 was encoded, but no Modbus parser takes it (248..255 are
    reserved), so such a hand could never answer."""
    for hid in (0, 248, 254):
        with pytest.raises(ProtocolError, match="Modbus slave address"):
            ModbusCodec.encode_request(Request.read(hid, 1546, 12))
    assert ModbusCodec.encode_request(Request.read(247, 1546, 12))


# ----------------------------------------------------------------------------- properties

addr = st.integers(0, 0xFFFF)


@st.composite
def requests(draw, protocol: str):  # noqa: ANN001
    hid = draw(st.integers(0, 255) if protocol == "native" else st.integers(1, 247))
    a = draw(addr)
    if draw(st.booleans()):
        n = draw(st.integers(1, 252) if protocol == "native" else st.integers(1, 250))
        return Request.read(hid, a, n)
    n_max = 252 if protocol == "native" else 246
    return Request.write(hid, a, draw(st.binary(min_size=1, max_size=n_max)))


def _expected_request(protocol: str, req: Request) -> Request:
    if protocol == "native":
        return req
    if req.op == "read":  # whole registers
        return Request.read(req.hand_id, req.addr, 2 * ((req.nbytes + 1) // 2))
    data = req.data if len(req.data) % 2 == 0 else req.data + b"\x00"
    return Request.write(req.hand_id, req.addr, data)


@pytest.mark.parametrize("protocol", ["native", "modbus"])
@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_request_round_trip(protocol, data):
    codec = get_codec(protocol)
    req = data.draw(requests(protocol))
    frame = codec.encode_request(req)
    assert len(frame) == codec.request_size(req)
    p = codec.request_parser()
    got = p.feed(frame)
    assert got == [_expected_request(protocol, req)] and p.pending == 0 and p.bad_frames == 0


@pytest.mark.parametrize("protocol", ["native", "modbus"])
@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_reply_round_trip_and_match(protocol, data):
    codec = get_codec(protocol)
    req = data.draw(requests(protocol))
    ok = data.draw(st.booleans())
    payload = data.draw(st.binary(min_size=req.nbytes, max_size=req.nbytes)) if req.op == "read" else None
    if protocol == "native" and req.op == "read":
        ok = True  # the native protocol has no error reply for reads
    frame = codec.encode_reply(req, payload, ok)
    if ok:
        assert len(frame) == codec.reply_size(req)
    (rep,) = codec.reply_parser().feed(frame)
    assert codec.matches(req, rep) and rep.ok == ok
    if req.op == "read" and ok:
        assert rep.data[: req.nbytes] == payload


@pytest.mark.parametrize("protocol", ["native", "modbus"])
@settings(max_examples=100, deadline=None)
@given(data=st.data())
def test_concatenated_frames_in_any_chunking_parse_in_order(protocol, data):
    codec = get_codec(protocol)
    reqs = data.draw(st.lists(requests(protocol), min_size=1, max_size=5))
    stream = b"".join(codec.encode_request(r) for r in reqs)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=8)))
    p = codec.request_parser()
    got = []
    prev = 0
    for c in [*cuts, len(stream)]:
        got += p.feed(stream[prev:c])
        prev = c
    assert got == [_expected_request(protocol, r) for r in reqs]


@pytest.mark.parametrize("protocol", ["native", "modbus"])
@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_a_corrupted_stream_yields_only_frames_it_really_contains(protocol, data):
    """Garbage, bit flips and truncation around valid frames: whatever the parser returns
    is a checksum-valid frame of the stream (the fuzzer's reference scanner)."""
    codec = get_codec(protocol)
    reqs = data.draw(st.lists(requests(protocol), min_size=1, max_size=3))
    stream = bytearray(data.draw(st.binary(max_size=8)))
    for r in reqs:
        stream += codec.encode_request(r) + data.draw(st.binary(max_size=4))
    for _ in range(data.draw(st.integers(0, 3))):
        i = data.draw(st.integers(0, len(stream) - 1))
        stream[i] ^= 1 << data.draw(st.integers(0, 7))
    stream = bytes(stream[: data.draw(st.integers(1, len(stream)))])
    ref = fuzz_codec.ref_native if protocol == "native" else fuzz_codec.ref_modbus
    valid = ref(stream, False)
    got = codec.request_parser().feed(stream)
    assert all(fuzz_codec.key(f) in valid for f in got)
