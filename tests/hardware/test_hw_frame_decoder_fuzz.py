"""The frame decoder and the message table under random and mutated input.

Properties: the decoder never raises on any byte stream; every frame it
accepts has a correct CRC (recomputed here with a bit-by-bit CRC, not the
module's table); a single corrupted byte in the CRC-covered body of a frame
is always rejected; valid frames are recovered from garbage and from any
way of splitting the stream; message payloads decode to what was encoded
and malformed payloads raise ProtocolError only.
"""
from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hardware import protocol as P
from hardware.crc import crc16
from hardware.errors import ProtocolError
from hardware.framing import MAX_PAYLOAD, SYNC, FrameDecoder, encode_frame

SETTINGS = settings(max_examples=300, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


def crc_bitwise(data: bytes) -> int:
    """CRC-16/CCITT-FALSE written bit by bit (independent of hardware.crc's table)."""
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def test_crc_check_value():
    assert crc16(b"123456789") == 0x29B1
    assert crc_bitwise(b"123456789") == 0x29B1


frames = st.builds(lambda seq, tid, pl: encode_frame(seq, tid, pl),
                   st.integers(0, 255), st.integers(0, 255), st.binary(max_size=MAX_PAYLOAD))


def frame_crc_ok(fr) -> bool:
    body = bytes((len(fr.payload) + 2, fr.seq, fr.type_id)) + fr.payload
    raw = encode_frame(fr.seq, fr.type_id, fr.payload)
    return crc_bitwise(body) == (raw[-2] << 8 | raw[-1])


@SETTINGS
@given(st.binary(max_size=2000))
def test_random_bytes_never_raise_and_accepted_frames_have_good_crc(data):
    dec = FrameDecoder()
    out = dec.feed(data) + dec.expire()
    for fr in out:
        assert frame_crc_ok(fr)
    assert dec.rejected_bytes <= len(data)


@SETTINGS
@given(frames, st.data())
def test_single_corrupted_body_byte_is_always_rejected(raw, data):
    pos = data.draw(st.integers(2, len(raw) - 1), label="position")   # SEQ..CRC (LEN kept)
    flip = data.draw(st.integers(1, 255), label="xor")
    bad = bytearray(raw)
    bad[pos] ^= flip
    dec = FrameDecoder()
    got = dec.feed(bytes(bad)) + dec.expire()
    original = (raw[2], raw[3], raw[4:-2])
    # nothing accepted can be the corrupted frame; a frame found inside it must be a valid one
    for fr in got:
        assert frame_crc_ok(fr)
        assert (fr.seq, fr.type_id, fr.payload) != (bad[2], bad[3], bytes(bad[4:-2]))
    assert original not in [(f.seq, f.type_id, f.payload) for f in got]


@SETTINGS
@given(frames, st.integers(0, 255))
def test_mutated_length_byte_never_yields_a_bad_crc_frame(raw, ln):
    bad = bytearray(raw)
    bad[1] = ln
    dec = FrameDecoder()
    got = dec.feed(bytes(bad) + bytes(300)) + dec.expire()
    for fr in got:
        assert frame_crc_ok(fr)


@SETTINGS
@given(st.binary(max_size=300), st.lists(frames, min_size=1, max_size=5), st.data())
def test_frames_are_recovered_from_garbage_and_any_split(garbage, fs, data):
    stream = garbage + b"".join(fs) + bytes(300)      # trailing zeros: no sync, flush a stalled candidate
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=8), label="cuts"))
    dec = FrameDecoder()
    got = []
    prev = 0
    for c in cuts + [len(stream)]:
        got += dec.feed(stream[prev:c])
        prev = c
    got += dec.expire()
    want = [(r[2], r[3], r[4:-2]) for r in fs]
    keys = [(f.seq, f.type_id, f.payload) for f in got]
    # every frame comes out, in order (a chance CRC match inside the garbage may add one before them)
    pos = 0
    for w in want:
        assert w in keys[pos:]
        pos = keys.index(w, pos) + 1


def _field_value(kind, draw):
    if kind == "u":
        return draw(st.integers(0, 2 ** 63 - 1))
    if kind == "i":
        return draw(st.integers(-(2 ** 62), 2 ** 62))
    return draw(st.text(max_size=20))


@SETTINGS
@given(st.sampled_from(sorted(P.BY_NAME)), st.data())
def test_every_message_round_trips(name, data):
    mt = P.BY_NAME[name]
    fields = {f: _field_value(k, data.draw) for f, k in mt.fields}
    items = []
    if mt.group:
        n = data.draw(st.integers(0, 5))
        items = [tuple(_field_value(k, data.draw) for _, k in mt.group) for _ in range(n)]
    tid, payload = P.encode(name, items=items, **fields)
    msg = P.decode(tid, payload)
    assert msg.name == name and msg.fields == fields and list(msg.items) == items


@SETTINGS
@given(st.integers(0, 255), st.binary(max_size=300))
def test_random_payloads_raise_only_protocol_error(tid, payload):
    try:
        msg = P.decode(tid, payload)
    except ProtocolError:
        return
    # accepted: it must re-encode to the same bytes (no silent garbage)
    assert P.encode(msg.name, items=msg.items, **msg.fields) == (tid, payload)


def test_encoder_refuses_bad_fields():
    with pytest.raises(ProtocolError, match="missing field"):
        P.encode("move_start")
    with pytest.raises(ProtocolError, match="negative"):
        P.encode("move_start", clock=-1)
    with pytest.raises(ProtocolError, match="unknown fields"):
        P.encode("stop", speed=3)
    with pytest.raises(ProtocolError, match="integer"):
        P.encode("move_start", clock=1.5)
    with pytest.raises(ProtocolError, match="unknown message"):
        P.encode("reboot")
    with pytest.raises(ProtocolError, match="exceeds"):
        encode_frame(0, 1, bytes(MAX_PAYLOAD + 1))


def test_sync_byte_inside_payload_does_not_break_framing():
    raw = encode_frame(SYNC, SYNC, bytes([SYNC] * 40))
    dec = FrameDecoder()
    got = dec.feed(b"\x7e\x05" + raw)
    assert [(f.seq, f.type_id, f.payload) for f in got] == [(SYNC, SYNC, bytes([SYNC] * 40))]
