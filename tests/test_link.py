"""The link's frames, on both sides: the Python codec (the ``cobs`` and ``crc`` packages) and the C the
Arduino library is generated with (``codegen.link_c``, compiled here with the host compiler, -Wall
-Wextra -Werror), against each other: every message round-trips, COBS and the CRC agree, and thousands of
corrupted frames are all rejected, for the same reason on both sides, with every valid frame around them
accepted."""

from __future__ import annotations

import ctypes
import math
import struct
import subprocess

import numpy as np
import pytest

from flyinghand_sym.link import codec
from flyinghand_sym.link.faults import corrupt
from flyinghand_sym.link.messages import (
    BY_NAME,
    HEADER,
    MAX_FRAME,
    MESSAGES,
    PROTOCOL_VERSION,
    SEQ_WINDOW,
    Reject,
    next_challenge,
)
from flyinghand_sym.testing.link_frames import random_values


@pytest.fixture(scope="module")
def clink(tmp_path_factory):
    """The generated fh_link.c as a host shared library."""
    from flyinghand_sym.codegen.link_c import link_files

    d = tmp_path_factory.mktemp("link")
    for name, text in link_files().items():
        (d / name).write_text(text)
    # the test's own accessor of the receiver's counters (the struct's layout stays the compiler's)
    (d / "rejected.c").write_text('#include "fh_link.h"\n'
                                  "unsigned fh_test_rejected(const fh_link_rx *rx, int reason)\n"
                                  "{ return rx->rejected[reason - 1]; }\n")
    so = d / "libfhlink.so"
    r = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O2", "-fPIC", "-shared",
                        "-o", str(so), str(d / "fh_link.c"), str(d / "rejected.c")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    lib = ctypes.CDLL(str(so))
    lib.fh_link_crc16.restype = ctypes.c_uint16
    lib.fh_link_crc16.argtypes = [ctypes.c_char_p, ctypes.c_size_t]
    lib.fh_link_cobs_encode.restype = ctypes.c_size_t
    lib.fh_link_cobs_encode.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_char_p]
    lib.fh_link_decode.restype = ctypes.c_int
    lib.fh_link_decode.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_void_p]
    lib.fh_link_encode.restype = ctypes.c_size_t
    lib.fh_link_encode.argtypes = [ctypes.c_uint8, ctypes.c_uint16, ctypes.c_uint16, ctypes.c_uint32, ctypes.c_void_p,
                                   ctypes.c_char_p]
    lib.fh_link_push.restype = ctypes.c_int
    lib.fh_link_push.argtypes = [ctypes.c_void_p, ctypes.c_uint8]
    lib.fh_test_rejected.restype = ctypes.c_uint
    lib.fh_test_rejected.argtypes = [ctypes.c_void_p, ctypes.c_int]
    lib.fh_link_tx_begin.restype = ctypes.c_size_t
    lib.fh_link_tx_begin.argtypes = [ctypes.c_void_p, ctypes.c_uint8, ctypes.c_uint16, ctypes.c_uint16, ctypes.c_uint32,
                                     ctypes.c_void_p]
    lib.fh_link_rx_init.restype = None
    lib.fh_link_rx_init.argtypes = [ctypes.c_void_p, ctypes.c_uint16]
    lib.fh_link_next_challenge.restype = ctypes.c_uint16
    lib.fh_link_next_challenge.argtypes = [ctypes.c_uint16]
    lib.fh_link_tx_next.restype = ctypes.c_int
    lib.fh_link_tx_next.argtypes = [ctypes.c_void_p]
    return lib


def _c_decode(lib, frame: bytes):
    """(reason, re-encoded frame or None) from the C decoder and encoder."""
    hdr, msg, out = ctypes.create_string_buffer(64), ctypes.create_string_buffer(512), ctypes.create_string_buffer(512)
    body = frame[:-1] if frame.endswith(b"\x00") else frame
    r = lib.fh_link_decode(body, len(body), hdr, msg)
    if r != 0:
        return r, None
    # fh_link_header as the host compiler lays it out: version, id, session, seq, then t_us aligned to 4
    mid, session, seq = hdr.raw[1], *struct.unpack_from("<HH", hdr.raw, 2)
    t_us = struct.unpack_from("<I", hdr.raw, 8)[0]
    n = lib.fh_link_encode(mid, session, seq, t_us, msg, out)
    return 0, out.raw[:n]


def test_the_crc_is_mcrf4xx_and_both_sides_agree(clink, rng):
    assert codec.crc16(b"123456789") == 0x6F91           # CRC-16/MCRF4XX's check value
    assert clink.fh_link_crc16(b"123456789", 9) == 0x6F91
    for n in (0, 1, 7, 90, 254):
        data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert clink.fh_link_crc16(data, n) == codec.crc16(data)


def test_cobs_of_the_c_side_is_the_cobs_packages(clink, rng):
    from cobs import cobs

    for n in (1, 2, 10, 90, 253, 254):
        for zeros in (0.0, 0.3, 1.0):
            data = bytes(0 if rng.random() < zeros else int(b) for b in rng.integers(1, 256, n))
            out = ctypes.create_string_buffer(n + 2)
            k = clink.fh_link_cobs_encode(data, n, out)
            assert out.raw[:k] == cobs.encode(data), (n, zeros)


@pytest.mark.parametrize("name", [m.name for m in MESSAGES])
def test_every_message_round_trips_between_python_and_c(clink, rng, name):
    """Python encode -> Python decode gives the values (as float32); Python encode -> C decode -> C
    encode gives the same bytes, for random values across each field's range."""
    m = BY_NAME[name]
    for _ in range(50):
        vals = random_values(m, rng)
        frame = codec.encode(name, seq=int(rng.integers(0, 65536)), t_us=int(rng.integers(0, 2 ** 32)),
                             session=int(rng.integers(0, 65536)), **vals)
        assert len(frame) <= MAX_FRAME and frame.count(0) == 1 and frame[-1] == 0
        got = codec.decode(frame[:-1])
        assert got.message is m
        for f in m.fields:
            want = np.asarray(vals[f.name], dtype=np.float32 if f.type == "f32" else np.int64)
            assert np.array_equal(np.asarray(got.values[f.name]), want), f.name
        r, again = _c_decode(clink, frame)
        assert r == 0 and again == frame


def test_the_sender_spread_over_calls_sends_the_encoders_bytes(clink, rng):
    """fh_link_tx_begin / fh_link_tx_next (COBS a byte at a time, as the firmware sends its telemetry) give
    fh_link_encode's bytes, which the Python decoder takes, for 50 random frames of every message, payloads
    with and without zero bytes; an unknown id sends nothing."""
    tx, msg, out = ctypes.create_string_buffer(256), ctypes.create_string_buffer(512), ctypes.create_string_buffer(512)
    for m in MESSAGES:
        for k in range(50):
            least = {f.name: max(f.lo, 0) if math.isfinite(f.lo) else 0 for f in m.fields}     # 0, or the least taken
            vals = random_values(m, rng) if k % 5 else {f.name: [least[f.name]] * f.count if f.count > 1
                                                        else least[f.name] for f in m.fields}
            frame = codec.encode(m.name, k + 1, int(rng.integers(0, 2 ** 32)), 7 * k, **vals)
            r, _ = _c_decode(clink, frame)
            assert r == 0
            body = frame[:-1]
            clink.fh_link_decode(body, len(body), ctypes.create_string_buffer(64), msg)
            t_us = struct.unpack_from("<I", codec.cobs.decode(body), 6)[0]
            n = clink.fh_link_encode(m.id, 7 * k, k + 1, t_us, msg, out)
            assert clink.fh_link_tx_begin(tx, m.id, 7 * k, k + 1, t_us, msg) > 0
            sent = bytearray()
            while (b := clink.fh_link_tx_next(tx)) >= 0:
                sent.append(b)
            assert bytes(sent) == out.raw[:n] == frame, m.name
    assert clink.fh_link_tx_begin(tx, 99, 0, 1, 0, msg) == 0 and clink.fh_link_tx_next(tx) == -1


def test_ranges_just_inside_are_accepted_and_just_outside_rejected_on_both_sides(clink):
    base = {"p_ref": [0.0, 0.0, 0.15], "s_ref": 0.01, "state": 1}
    f = BY_NAME["setpoint"].fields[0]
    inside = float(np.nextafter(np.float32(f.hi), np.float32(0)))
    for v, ok in ((f.hi, True), (inside, True), (float(np.nextafter(np.float32(f.hi), np.float32(2))), False),
                  (math.nan, False), (math.inf, False)):
        vals = dict(base, p_ref=[v, 0.0, 0.15])
        if ok:
            frame = codec.encode("setpoint", 1, 0, **vals)
            assert _c_decode(clink, frame)[0] == 0
        else:
            with pytest.raises(codec.LinkError) as e:
                codec.encode("setpoint", 1, 0, **vals)
            assert e.value.reason == Reject.RANGE
            # the same frame built by hand reaches the C decoder: rejected for its range
            raw = HEADER.pack(PROTOCOL_VERSION, 1, 0, 1, 0) + struct.pack("<3ffB", v, 0.0, 0.15, 0.01, 1)
            from cobs import cobs
            frame = cobs.encode(raw + codec.crc16(raw).to_bytes(2, "little"))
            assert _c_decode(clink, frame)[0] == Reject.RANGE
            with pytest.raises(codec.LinkError) as e:
                codec.decode(frame)
            assert e.value.reason == Reject.RANGE
    with pytest.raises(codec.LinkError):
        codec.encode("setpoint", 1, 0, **dict(base, state=3))


@pytest.mark.slow
def test_ten_thousand_corrupted_frames_are_all_rejected_and_every_valid_one_accepted(clink, rng):
    """Bit flips (1 to 3), truncations, insertions, random bytes, replays of an accepted frame and
    out-of-range values, 2,000 of each kind (12,000), each between two valid frames of the session, through
    the C receiver byte by byte and the Python Decoder as the board's: none of them accepted, every valid
    frame accepted, and both sides reject each corrupted frame for the same reason."""
    rx = ctypes.create_string_buffer(4096)
    clink.fh_link_rx_init(rx, 77)
    dec = codec.Decoder(board=True, challenge=77)
    session, seq = 0x5151, 1
    kinds = ["flip", "truncate", "insert", "random", "replay", "range"]
    accepted = rejected = 0

    def push(data: bytes) -> list[int]:
        return [r for r in (clink.fh_link_push(rx, b) for b in data) if r]

    def valid() -> bytes:
        nonlocal seq
        seq = (seq + 1) & 0xFFFF
        m = MESSAGES[int(rng.integers(0, len(MESSAGES)))]
        while m.name == "session":
            m = MESSAGES[int(rng.integers(0, len(MESSAGES)))]
        return codec.encode(m.name, seq, int(rng.integers(0, 2 ** 32)), session, **random_values(m, rng))

    start = codec.encode("session", 1, 0, session, challenge=77)
    assert push(start) == [1] and len(dec.feed(start)) == 1
    last = valid()
    assert push(last) == [1] and len(dec.feed(last)) == 1
    for i in range(12000):
        kind = kinds[i % len(kinds)]
        if kind == "replay":
            bad = last
        elif kind == "range":
            raw = HEADER.pack(PROTOCOL_VERSION, 1, session, (seq + 1) & 0xFFFF, 0) + struct.pack(
                "<3ffB", 0.0, 0.0, 0.1, 0.01, 7)
            from cobs import cobs
            bad = cobs.encode(raw + codec.crc16(raw).to_bytes(2, "little")) + b"\x00"
        else:
            bad = corrupt(last, rng, kind) + b"\x00"
        before = dict(dec.rejected)
        got_c, got_py = push(bad), dec.feed(bad)
        if bad != b"\x00":
            assert got_c == [2] and got_py == [], (kind, bad.hex())
            why = [r for r in Reject if dec.rejected[r] != before[r]]
            assert len(why) == 1
            body = bad[:-1]
            c_reason = _c_decode(clink, body)[0] if kind != "replay" else Reject.SEQUENCE
            assert c_reason == why[0], (kind, c_reason, why[0])
            rejected += 1
        last = valid()
        assert push(last) == [1] and len(dec.feed(last)) == 1, kind
        accepted += 1
    assert rejected >= 11900 and accepted == 12000
    assert sum(dec.rejected.values()) == rejected
    # the receiver (COBS and the CRC a byte at a time) counted each reason as the Python decoder did
    assert {r: clink.fh_test_rejected(rx, int(r)) for r in Reject} == dict(dec.rejected)


def test_sessions_the_c_receiver_and_the_python_decoder_give_the_same_verdict(clink, rng):
    """The board's receiver on both sides over 6,000 well-formed frames that probe the sessions: session
    starts with the current, a spent or a random challenge and with id 0, frames of the session, of an old
    session, of none, numbered 1..SEQ_WINDOW ahead, just past it, far ahead (30,000), equal and behind, and
    replays of every kind of them: the same verdict on every frame, the same state after it (the session,
    the challenge, the last number), and a frame far ahead moves nothing, so the next in-window frame is
    taken. The challenge steps as the xorshift does (its C is the Python's)."""
    assert all(clink.fh_link_next_challenge(x) == next_challenge(x) for x in range(1, 65536, 97))
    rx = ctypes.create_string_buffer(4096)
    clink.fh_link_rx_init(rx, 0)             # a zero seed is taken as 1, on both sides
    dec = codec.Decoder(board=True, challenge=1)
    sent: list[bytes] = []
    sessions = [0x0101]
    taken = {"session": 0, "other": 0}
    for i in range(6000):
        kind = int(rng.integers(0, 9))
        cur = dec.session
        last = dec.last_seq or 0
        if kind == 0 or cur == 0:           # a session start, its challenge the current one or not
            ch = dec.challenge if rng.random() < 0.6 else int(rng.integers(1, 65536))
            sid = int(rng.integers(1, 65536)) if rng.random() < 0.9 else 0
            f = codec.encode("session", int(rng.integers(0, 65536)), 0, sid, challenge=ch)
            if sid:
                sessions.append(sid)
        elif kind == 1 and sent:            # a replay of anything sent before
            f = sent[int(rng.integers(0, len(sent)))]
        else:
            ahead = {2: int(rng.integers(1, SEQ_WINDOW + 1)), 3: SEQ_WINDOW + 1, 4: 30000, 5: 0,
                     6: -int(rng.integers(1, 100)), 7: 1, 8: int(rng.integers(1, 4))}[kind]
            sid = cur if kind != 7 else sessions[int(rng.integers(0, len(sessions)))]
            f = codec.encode("setpoint", (last + ahead) & 0xFFFF, 0, sid, p_ref=[0.0, 0.0, 0.1], s_ref=0.0, state=0)
        before = (dec.session, dec.challenge, dec.last_seq)
        got_py = len(dec.feed(f))
        got_c = [r for r in (clink.fh_link_push(rx, b) for b in f) if r]
        assert got_c == [1 if got_py else 2], (i, kind, f.hex(), before)
        if got_py:
            taken["session" if codec.decode(f[:-1]).message.name == "session" else "other"] += 1
        sent.append(f)
    assert {r: clink.fh_test_rejected(rx, int(r)) for r in Reject} == dict(dec.rejected)
    assert dec.rejected[Reject.SESSION] > 500 and dec.rejected[Reject.SEQUENCE] > 500
    assert taken["session"] > 100 and taken["other"] > 1000, taken


def test_the_boards_session_rules_on_named_cases():
    """The board's receiver (Python; the C gives the same verdicts, above): nothing before a session; a
    session start with a spent challenge (a recording of one) is refused; an old session's frames are
    refused after a new one; a frame 30,000 ahead is refused and the real station's next frame is taken."""
    dec = codec.Decoder(board=True, challenge=9)

    def sp(seq, sid):
        return codec.encode("setpoint", seq, 0, sid, p_ref=[0.0, 0.0, 0.1], s_ref=0.0, state=0)
    assert dec.feed(sp(1, 0)) == [] and dec.rejected[Reject.SESSION] == 1       # before any session
    first = codec.encode("session", 10, 0, 0x1111, challenge=9)
    assert len(dec.feed(first)) == 1 and dec.session == 0x1111 and dec.challenge == next_challenge(9)
    old = [sp(10 + k, 0x1111) for k in range(1, 4)]
    assert all(len(dec.feed(f)) == 1 for f in old)
    assert dec.feed(first) == [] and dec.rejected[Reject.SESSION] == 2          # the recorded start, replayed
    second = codec.encode("session", 1, 0, 0x2222, challenge=dec.challenge)      # a restarted station
    assert len(dec.feed(second)) == 1 and dec.session == 0x2222
    assert all(dec.feed(f) == [] for f in old) and dec.rejected[Reject.SESSION] == 5
    assert dec.feed(sp(1 + 30000, 0x2222)) == [] and dec.rejected[Reject.SEQUENCE] == 1
    assert len(dec.feed(sp(2, 0x2222))) == 1 and dec.last_seq == 2             # nobody locked out


def test_the_docs_table_is_the_definitions():
    from conftest import ROOT

    from flyinghand_sym.link.messages import markdown_table

    text = (ROOT / "docs" / "LINK.md").read_text()
    assert text.endswith(markdown_table()), "docs/LINK.md is stale: paste `flyinghand link --table` under ## Messages"


def _cli(*args, cwd):
    import os
    import sys

    from conftest import ROOT

    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", *args], capture_output=True, text=True,
                          cwd=cwd, env=env)


@pytest.mark.slow
def test_dry_run_writes_the_missions_frames_in_order(tmp_path, params):
    """``flyinghand link --dry-run``: gains and arm, then a setpoint and the base motion every 10 ms (the
    ground station's 100 Hz) as the simulation logged them, then disarm; sequence numbers 1, 2, ..."""
    m = tmp_path / "m.toml"
    m.write_text("duration = 1.0\n")
    out = tmp_path / "frames.bin"
    r = _cli("link", "--mission", str(m), "--dry-run", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    dec = codec.Decoder()
    frames = dec.feed(out.read_bytes())
    assert sum(dec.rejected.values()) == 0
    names = [f.message.name for f in frames]
    n = int(round(1.0 * params.quadrotor.control_rate))
    assert names[:2] == ["gains", "arm"] and names[-1] == "arm" and frames[-1].values["armed"] == 0
    assert names[2:-1] == ["setpoint", "base_motion"] * n
    assert [f.seq for f in frames] == list(range(1, len(frames) + 1))
    sp = [f for f in frames if f.message.name == "setpoint"]
    assert [f.t_us for f in sp[:3]] == [0, 10000, 20000]
    assert np.allclose(sp[0].values["p_ref"], params.manipulator.home, atol=1e-6)
    bm = next(f for f in frames if f.message.name == "base_motion")
    assert np.linalg.norm(bm.values["g_m"]) == pytest.approx(params.environment.gravity, rel=1e-3)
    assert "frames" in r.stderr.splitlines()[-1]


@pytest.mark.slow
def test_every_message_round_trips_through_the_avr_decoder_and_back(tmp_path, rng):
    """On the ATmega2560 in simavr: the generated fh_link.c, fed every message type's frames (20 each,
    random values) byte by byte through fh_link_push, re-encodes each to the same bytes; corrupted frames
    (a bit flip, a replay) are rejected and counted; the decoding's cycles per frame are measured."""
    from conftest import ROOT, require

    from flyinghand_sym.codegen import avr

    require("the AVR toolchain and simavr", not avr.missing_tools(),
            "apt-get install -y gcc-avr avr-libc binutils-avr simavr libsimavr-dev")
    elf = avr.build_link_bench(ROOT / "generated" / "arduino" / "FlyingHand" / "src", tmp_path / "build")
    harness = avr.build_harness(tmp_path / "harness")
    frames, seq = [codec.encode("session", 1, 0, 0x3131, challenge=1)], 1       # the bench's receiver: seed 1
    for m in MESSAGES:
        for _ in range(20 if m.name != "session" else 0):
            seq += 1
            frames.append(codec.encode(m.name, seq, int(rng.integers(0, 2 ** 32)), 0x3131, **random_values(m, rng)))
    bad = bytearray(frames[-1])
    bad[3] ^= 0x10
    stream = b"".join(b"\x01" + bytes([len(f)]) + f for f in frames)
    stream += b"\x01" + bytes([len(bad)]) + bytes(bad) + b"\x01" + bytes([len(frames[-1])]) + frames[-1] + b"\xff"
    calls = avr.run_harness(harness, elf, stream)
    assert len(calls) == len(frames) + 2
    for (_, _, out), f in zip(calls, frames):
        assert out[0] == 1 and out[1:] == f
    assert calls[-2][2][0] == 2 and calls[-1][2][0] == 2             # the flip, then the replay: rejected
    counts = list(calls[-1][2][1:])
    assert counts[Reject.SEQUENCE - 1] == 1 and sum(counts) == 2
    worst = {m.name: max(c for (c, _, _), f in zip(calls, frames) if codec.decode(f[:-1]).message is m)
             for m in MESSAGES}         # the session start among them
    print("AVR cycles to decode a frame, worst per message:", worst)
    assert all(0 < c < 16e6 / 500 for c in worst.values())   # each within one 500 Hz period


def test_the_range_keys_order_floats_as_their_values(rng):
    """codegen.link_c.float_key, the integers fh_link_out compares a float's bits as: for finite float32s
    key(x) <= key(y) exactly when x <= y (-0 and +0 alike, subnormals and the largest floats included), and
    NaN and the infinities fall outside every finite range."""
    from flyinghand_sym.codegen.link_c import FLT_MAX, float_key

    special = np.array([0.0, -0.0, 1e-45, -1e-45, 1.17549435e-38, -1.17549435e-38, FLT_MAX, -FLT_MAX, 1.0, -1.0],
                       dtype=np.float32)
    x = np.concatenate([special, (rng.standard_normal(3000) * 10.0 ** rng.integers(-30, 30, 3000)).astype(np.float32)])
    keys = np.array([float_key(float(v)) for v in x])
    i, j = rng.integers(0, x.size, 20000), rng.integers(0, x.size, 20000)
    assert np.array_equal(keys[i] <= keys[j], x[i] <= x[j])
    lo, hi = float_key(-FLT_MAX), float_key(FLT_MAX)
    for bad in (np.inf, -np.inf, np.nan):
        bits = int(np.float32(bad).view(np.uint32))
        k = -(bits & 0x7FFFFFFF) if bits & 0x80000000 else bits
        assert not (lo <= k <= hi)
