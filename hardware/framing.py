"""Frames on the wire: ``7E | LEN | SEQ | TYPE | payload | CRC16 (big-endian)``.

``LEN`` counts SEQ + TYPE + payload (2..162 bytes, protocol v2); the CRC-16/CCITT-FALSE
covers LEN, SEQ, TYPE and payload.  There is no byte stuffing: after a bad
frame the decoder drops the start byte and hunts for the next ``7E``, so a
corrupted byte costs at most the frame it hits.  Every byte that is not part
of an accepted frame is counted in ``rejected_bytes``.
"""
from __future__ import annotations

from dataclasses import dataclass

from .crc import crc16
from .errors import ProtocolError

SYNC = 0x7E
MIN_BODY = 2          # SEQ + TYPE
MAX_BODY = 162       # v2: payload <= 160 bytes (fits an 8-bit MCU's receive buffer)
MAX_PAYLOAD = MAX_BODY - 2
OVERHEAD = 6          # sync, len, seq, type, crc x2


@dataclass(frozen=True)
class Frame:
    seq: int
    type_id: int
    payload: bytes


def encode_frame(seq: int, type_id: int, payload: bytes = b"") -> bytes:
    if not 0 <= seq <= 255 or not 0 <= type_id <= 255:
        raise ProtocolError(f"seq {seq} and type {type_id} must be bytes (0..255)")
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    body = bytes((len(payload) + 2, seq, type_id)) + bytes(payload)
    c = crc16(body)
    return bytes((SYNC,)) + body + bytes((c >> 8, c & 0xFF))


class FrameDecoder:
    """Incremental frame decoder: ``feed(bytes) -> [Frame]``; never raises on bad input.

    A partial frame that stalls (its bytes stop coming) is given up by
    ``expire()``, which the owner calls after an idle gap on the line.
    """

    def __init__(self):
        self._buf = bytearray()
        self.rejected_bytes = 0
        self.frames = 0
        self.crc_errors = 0

    @property
    def pending(self) -> int:
        return len(self._buf)

    def feed(self, data) -> list:
        self._buf += data
        out = []
        buf = self._buf
        i = 0
        n = len(buf)
        while i < n:
            if buf[i] != SYNC:
                j = buf.find(SYNC, i)
                j = n if j < 0 else j
                self.rejected_bytes += j - i
                i = j
                continue
            if i + 2 > n:
                break
            ln = buf[i + 1]
            if ln < MIN_BODY or ln > MAX_BODY:
                self.rejected_bytes += 1
                i += 1
                continue
            end = i + 2 + ln + 2
            if end > n:
                break
            body = buf[i + 1:i + 2 + ln]
            if crc16(body) == (buf[end - 2] << 8 | buf[end - 1]):
                out.append(Frame(body[1], body[2], bytes(body[3:])))
                self.frames += 1
                i = end
            else:
                self.crc_errors += 1
                self.rejected_bytes += 1
                i += 1
        del buf[:i]
        return out

    def expire(self) -> list:
        """Give up a stalled partial frame: drop its start byte and re-scan the rest."""
        if not self._buf:
            return []
        rest = bytes(self._buf[1:])
        self._buf.clear()
        self.rejected_bytes += 1
        return self.feed(rest)
