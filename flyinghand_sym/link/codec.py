"""Frames of the link's messages (``link.messages``) in Python: encode one, and a ``Decoder`` that
splits a byte stream at the 0x00 delimiters and accepts a frame only when its framing, length, CRC,
version, id, ranges and sequence number are all right, counting every rejected frame by its reason.
COBS is the ``cobs`` package's, the CRC-16/MCRF4XX the ``crc`` package's (configured here, its check
value 0x6F91 tested).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

from cobs import cobs
from crc import Calculator, Configuration

from .messages import (
    BY_ID,
    BY_NAME,
    CRC_SIZE,
    HEADER,
    MAX_FRAME,
    PROTOCOL_VERSION,
    SEQ_WINDOW,
    Message,
    Reject,
    next_challenge,
)

FLT_MAX = 3.4028234663852886e38
MCRF4XX = Configuration(width=16, polynomial=0x1021, init_value=0xFFFF, final_xor_value=0x0000,
                        reverse_input=True, reverse_output=True)
_CRC = Calculator(MCRF4XX)


class LinkError(ValueError):
    """A frame that cannot be sent or was rejected; ``reason`` is its ``Reject``."""

    def __init__(self, reason: Reject, text: str):
        super().__init__(text)
        self.reason = reason


def crc16(data: bytes) -> int:
    """CRC-16/MCRF4XX of ``data`` (MAVLink's X.25 checksum).

    Parameters
    ----------
    data : bytes
        The bytes.

    Returns
    -------
    int
        The checksum, 0..0xFFFF.
    """
    return _CRC.checksum(data)


def _flat(m: Message, values: dict) -> list:
    out = []
    for f in m.fields:
        if f.name not in values:
            raise LinkError(Reject.ID, f"{m.name}: missing field {f.name!r}")
        v = values[f.name]
        seq = list(v) if f.count > 1 or isinstance(v, (list, tuple)) else [v]
        if len(seq) != f.count:
            raise LinkError(Reject.LENGTH, f"{m.name}.{f.name}: {len(seq)} values, needs {f.count}")
        for x in seq:
            x = float(x) if f.type == "f32" else x
            if f.type != "f32" and (isinstance(x, bool) or int(x) != x):
                raise LinkError(Reject.RANGE, f"{m.name}.{f.name} = {x!r}: must be a whole number")
            if f.type == "f32":
                if not (math.isfinite(x) and abs(x) <= FLT_MAX):
                    raise LinkError(Reject.RANGE, f"{m.name}.{f.name} = {x!r}: not a finite float32 ({f.unit})")
                x = struct.unpack("<f", struct.pack("<f", x))[0]
            if not f.accepts(x):
                raise LinkError(Reject.RANGE, f"{m.name}.{f.name} = {x!r}: outside [{f.lo:g}, {f.hi:g}] ({f.unit})")
            out.append(x if f.type == "f32" else int(x))
    unknown = set(values) - {f.name for f in m.fields}
    if unknown:
        raise LinkError(Reject.ID, f"{m.name}: no field {sorted(unknown)[0]!r}")
    return out


def encode(name: str, seq: int, t_us: int, session: int = 0, **values) -> bytes:
    """One frame of message ``name``: COBS(header | payload | CRC) and the 0x00 delimiter.

    Parameters
    ----------
    name : str
        The message (``messages.BY_NAME``).
    seq : int
        Sequence number, 0..65535.
    t_us : int
        The sender's clock (us), 0..2^32 - 1 (wraps).
    session : int, default 0
        The link session the frame belongs to, 0..65535 (``messages``: the board takes its session's only).
    **values
        Every field of the message, each a number or a sequence of its count (its unit).

    Returns
    -------
    bytes
        The frame. Raises LinkError for an unknown message, a missing field or a value out of range.
    """
    m = BY_NAME.get(name)
    if m is None:
        raise LinkError(Reject.ID, f"no message {name!r} (known: {', '.join(BY_NAME)})")
    body = (HEADER.pack(PROTOCOL_VERSION, m.id, session & 0xFFFF, seq & 0xFFFF, t_us & 0xFFFFFFFF)
            + m.payload.pack(*_flat(m, values)))
    return cobs.encode(body + crc16(body).to_bytes(2, "little")) + b"\x00"


@dataclass(frozen=True)
class Frame:
    """An accepted frame: the message, its header fields and its values (lists for counts above 1)."""

    message: Message
    seq: int
    t_us: int
    values: dict
    session: int = 0


def decode(frame: bytes) -> Frame:
    """Decode one frame (without its 0x00 delimiter), checking framing, length, CRC, version, id and ranges
    (not the sequence: that is the ``Decoder``'s, which knows the last one).

    Parameters
    ----------
    frame : bytes
        The COBS-encoded bytes between two delimiters.

    Returns
    -------
    Frame
        Raises LinkError with its ``Reject`` reason.
    """
    if len(frame) > MAX_FRAME - 1:
        raise LinkError(Reject.LENGTH, f"{len(frame)} bytes, more than the largest frame ({MAX_FRAME - 1} without its "
                        "delimiter)")
    try:
        raw = cobs.decode(frame)
    except cobs.DecodeError as e:
        raise LinkError(Reject.FRAMING, f"COBS: {e}") from None
    if len(raw) < HEADER.size + CRC_SIZE:
        raise LinkError(Reject.LENGTH, f"{len(raw)} bytes, less than a header and its CRC")
    body, got = raw[:-CRC_SIZE], int.from_bytes(raw[-CRC_SIZE:], "little")
    if crc16(body) != got:
        raise LinkError(Reject.CRC, f"CRC {got:#06x}, computed {crc16(body):#06x}")
    version, mid, session, seq, t_us = HEADER.unpack_from(body)
    if version != PROTOCOL_VERSION:
        raise LinkError(Reject.VERSION, f"protocol version {version}, this side speaks {PROTOCOL_VERSION}")
    m = BY_ID.get(mid)
    if m is None:
        raise LinkError(Reject.ID, f"no message with id {mid}")
    if len(body) - HEADER.size != m.size:
        raise LinkError(Reject.LENGTH, f"{m.name}: {len(body) - HEADER.size} payload bytes, needs {m.size}")
    flat = list(m.payload.unpack_from(body, HEADER.size))
    values, i = {}, 0
    for f in m.fields:
        vals = flat[i:i + f.count]
        i += f.count
        for x in vals:
            if not f.accepts(x):
                raise LinkError(Reject.RANGE, f"{m.name}.{f.name} = {x!r}: outside [{f.lo:g}, {f.hi:g}] ({f.unit})")
        values[f.name] = vals if f.count > 1 else vals[0]
    return Frame(m, seq, t_us, values, session)


def newer(seq: int, last: int) -> bool:
    """RFC 1982 serial-number order on 16 bits: ``seq`` comes after ``last``.

    Parameters
    ----------
    seq, last : int
        Sequence numbers, 0..65535.

    Returns
    -------
    bool
        True when seq is ahead of last by 1..32767.
    """
    return 0 < ((seq - last) & 0xFFFF) < 0x8000


@dataclass
class Decoder:
    """A stream decoder: ``feed`` bytes, get the accepted frames; ``rejected`` counts the others per
    ``Reject`` reason.

    As the board's receiver (``board=True``, the generated C's rules, ``messages``): only the current
    session's frames, each 1..SEQ_WINDOW ahead of the last accepted one, and a ``session`` frame carrying
    the current ``challenge`` starts a session (the challenge then steps, ``next_challenge``). As the ground
    station's: the board's frames newer than the last (RFC 1982), the window started again whenever the
    header's session changes (the board's reset, a new session)."""

    rejected: dict = field(default_factory=lambda: {r: 0 for r in Reject})
    last_seq: int | None = None
    board: bool = False
    session: int = 0           # the board's session (board) or the one the board's frames carry (station)
    challenge: int = 1         # the board's current challenge (board)
    _buf: bytearray = field(default_factory=bytearray)
    _overflow: bool = False    # the frame being received is already longer than any: dropped as it comes
    received: int = 0          # bytes fed in all

    def _verdict(self, f: Frame) -> Reject | None:
        """The session's and the sequence's verdict on a well-formed frame (None: taken), the state moved
        only for a taken one."""
        if not self.board:
            if f.session != self.session:
                self.session, self.last_seq = f.session, None
            if self.last_seq is not None and not newer(f.seq, self.last_seq):
                return Reject.SEQUENCE
            self.last_seq = f.seq
            return None
        if f.message.name == "session":
            if f.session == 0 or f.values["challenge"] != self.challenge:
                return Reject.SESSION
            self.session, self.last_seq, self.challenge = f.session, f.seq, next_challenge(self.challenge)
            return None
        if self.session == 0 or f.session != self.session:
            return Reject.SESSION
        if not 1 <= ((f.seq - self.last_seq) & 0xFFFF) <= SEQ_WINDOW:
            return Reject.SEQUENCE
        self.last_seq = f.seq
        return None

    def feed(self, data: bytes) -> list[Frame]:
        """Accept what ``data`` completes.

        Parameters
        ----------
        data : bytes
            Bytes as read from the port.

        Returns
        -------
        list of Frame
            The frames accepted, in order.
        """
        out = []
        self.received += len(data)
        self._buf += data
        while True:
            k = self._buf.find(0)
            if k < 0:
                break
            chunk, self._buf = bytes(self._buf[:k]), self._buf[k + 1:]
            if self._overflow:      # the end of a frame longer than any: one LENGTH, as the C receiver says
                self._overflow = False
                self.rejected[Reject.LENGTH] += 1
                continue
            if not chunk:
                continue
            try:
                f = decode(chunk)
            except LinkError as e:
                self.rejected[e.reason] += 1
                continue
            why = self._verdict(f)
            if why is not None:
                self.rejected[why] += 1
                continue
            out.append(f)
        if len(self._buf) > MAX_FRAME - 1:     # no delimiter within the longest frame: bounded, never kept
            self._overflow = True
            self._buf = bytearray()
        return out
