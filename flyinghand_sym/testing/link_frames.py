"""Frames for the link's tests: random valid values and the ways a frame is corrupted on the wire."""

from __future__ import annotations

import math

from ..link.faults import corrupt


def random_values(m, rng) -> dict:
    """Random values of message m's fields, each within its accepted range (floats within +-1e6).

    Parameters
    ----------
    m : Message
        The message (``link.messages``).
    rng : numpy.random.Generator
        The random source.

    Returns
    -------
    dict
        Field name -> value (a list for an array field), in the fields' units.
    """
    vals = {}
    for f in m.fields:
        if f.type == "f32":
            lo = max(f.lo, -1e6) if math.isfinite(f.lo) else -1e6
            hi = min(f.hi, 1e6) if math.isfinite(f.hi) else 1e6
            v = rng.uniform(lo, hi, f.count)
        else:
            top = {"u8": 255, "u16": 65535, "u32": 2 ** 32 - 1}[f.type]
            lo = max(f.lo, 0) if math.isfinite(f.lo) else 0
            hi = min(f.hi, top) if math.isfinite(f.hi) else top
            v = rng.integers(lo, hi + 1, f.count)
        vals[f.name] = [float(x) if f.type == "f32" else int(x) for x in v] if f.count > 1 else (
            float(v[0]) if f.type == "f32" else int(v[0]))
    return vals


KINDS = ("flip", "truncate", "insert", "random", "replay", "range")
BOARD_MESSAGES = ("setpoint", "base_motion", "gains", "arm")


def out_of_range_setpoint(seq: int, session: int = 0) -> bytes:
    """A setpoint frame with the hybrid state 7: well framed, its CRC right, a value out of its range.

    Parameters
    ----------
    seq : int
        Its sequence number.
    session : int, default 0
        Its session.

    Returns
    -------
    bytes
        The frame with its delimiter.
    """
    import struct

    from cobs import cobs

    from ..link import codec
    from ..link.messages import HEADER, PROTOCOL_VERSION

    raw = HEADER.pack(PROTOCOL_VERSION, 1, session, seq & 0xFFFF, 0) + struct.pack("<3ffB", 0.0, 0.0, 0.12, 0.0, 7)
    return cobs.encode(raw + codec.crc16(raw).to_bytes(2, "little")) + b"\x00"


def board_values(name: str, c: dict, rng) -> dict:
    """Values the flight firmware takes: a setpoint inside the setpoint box, gains within the accepted range,
    the base motion anywhere in its fields' ranges, arm = 1.

    Parameters
    ----------
    name : str
        The message (``setpoint``, ``base_motion``, ``gains`` or ``arm``).
    c : dict
        ``codegen.firmware.firmware_constants`` of the board.
    rng : numpy.random.Generator
        The random source.

    Returns
    -------
    dict
        Field name -> value, in the fields' units (m, N/m, N*s/m, m/s^2, rad/s, rad/s^2).
    """
    import numpy as np

    from ..link.messages import BY_NAME

    if name == "setpoint":
        lo, hi = np.asarray(c.box_lo), np.asarray(c.box_hi)
        return {"p_ref": [float(x) for x in rng.uniform(lo, hi)], "s_ref": float(rng.uniform(0, c.s_grasp)),
                "state": int(rng.integers(0, 3))}
    if name == "gains":
        return {"K": [float(rng.uniform(*c.K_range))] * 3, "D": [float(rng.uniform(*c.D_range))] * 3,
                "K_h": float(rng.uniform(*c.K_h_range)), "D_h": float(rng.uniform(*c.D_h_range))}
    if name == "arm":
        return {"armed": 1}
    return random_values(BY_NAME[name], rng)


TEST_SESSION = 0x2A2A  # the session the tests' streams start


def session_start(challenge: int, seq: int = 1) -> bytes:
    """The ``session`` frame of ``TEST_SESSION`` answering ``challenge``.

    Parameters
    ----------
    challenge : int
        The board's challenge.
    seq : int, default 1
        Its sequence number (the window's start).

    Returns
    -------
    bytes
        The frame.
    """
    from ..link import codec

    return codec.encode("session", seq, 0, TEST_SESSION, challenge=challenge)


def corrupted_stream(n: int, c: dict, rng, challenge: int) -> bytes:
    """The bytes of a session start and ``arm``, then n corrupted frames (the six KINDS in turn), each followed
    by a valid frame of the messages the board takes (in turn), numbered from 1 in ``TEST_SESSION``.

    Parameters
    ----------
    n : int
        Corrupted frames.
    c : dict
        ``firmware_constants`` of the board.
    rng : numpy.random.Generator
        The random source.
    challenge : int
        The board's challenge (``boot_challenge``).

    Returns
    -------
    bytes
        The wire.
    """
    from ..link import codec

    seq = 2
    last = codec.encode("arm", seq, 0, TEST_SESSION, armed=1)
    out = [session_start(challenge), last]
    for i in range(n):
        kind = KINDS[i % len(KINDS)]
        if kind == "replay":
            bad = last
        elif kind == "range":
            bad = out_of_range_setpoint(seq + 1, TEST_SESSION)
        else:
            bad = corrupt(last, rng, kind) + b"\x00"
        name = BOARD_MESSAGES[i % len(BOARD_MESSAGES)]
        seq += 1
        last = codec.encode(name, seq & 0xFFFF, 0, TEST_SESSION, **board_values(name, c, rng))
        out += [bad, last]
    return b"".join(out)
