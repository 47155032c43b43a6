"""The link's messages, defined once: the C side (packed structs, encode, decode: ``codegen.link_c``),
the Python side (``link.codec``) and the documentation's table (``markdown_table``) are all made from
``MESSAGES``; no message layout is kept anywhere else.

A frame on the wire is COBS(header | payload | crc) followed by one 0x00 byte. The header is

    version u8 | id u8 | session u16 | seq u16 | t_us u32

(little endian, as the ATmega2560 and x86 store numbers), ``session`` the link session the frame belongs
to, ``seq`` the sender's sequence number within it and ``t_us`` the sender's clock in microseconds.
``crc`` is the CRC-16/MCRF4XX (MAVLink's X.25 checksum: polynomial 0x1021 reflected, initial 0xFFFF, no
final XOR; check value 0x6F91) of header and payload, stored little endian.

Sessions (the board's receiver, ``codec.Decoder(board=True)`` and the generated C alike): the board
accepts the ground station's frames of its current session only, each ``seq`` ahead of the last accepted
one by 1 to ``SEQ_WINDOW`` (RFC 1982 serial numbers): a stale or replayed frame, or one numbered further
ahead than the link could have lost, is rejected and moves nothing, so it locks nobody out. A ground
station starts a session (after its own start, the board's reset, or when its frames are no longer
taken) with a ``session`` frame: a fresh nonzero session id in its header and the board's current
``challenge``, which the board announces in every telemetry frame. The board takes it when the challenge
is its current one, makes its id the session, the frame's ``seq`` the window's start, and draws a new
challenge: a recorded session start, replayed, carries a spent challenge and is refused, and so is every
frame of an old session. The board's own frames carry its session (0 before the first), and the ground
station's receiver starts its window again whenever that changes (the board's reset, a new session).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from enum import IntEnum

PROTOCOL_VERSION = 2
BAUD = 115200  # bit/s: the serial port's rate on both ends (8N1: 11,520 bytes/s)
HEADER = struct.Struct("<BBHHI")  # version, id, session, seq, t_us
# the board takes a frame numbered at most this far ahead of the last accepted one: the frames a burst of
# losses can take (about 5 s of the ground station's 100 Hz setpoints and base motion)
SEQ_WINDOW = 1024
CRC_SIZE = 2

# a field's scalar types: struct code, C type, bytes
TYPES = {"f32": ("f", "float", 4), "u8": ("B", "uint8_t", 1), "u16": ("H", "uint16_t", 2),
         "u32": ("I", "uint32_t", 4)}


class Reject(IntEnum):
    """Why a received frame was rejected (counted per reason in the telemetry, never half-applied; 0 is an
    accepted frame, as the C decoder returns it)."""

    FRAMING = 1   # the COBS framing does not decode
    LENGTH = 2    # shorter than a header and CRC, or not the length of its message
    CRC = 3       # the checksum does not match
    VERSION = 4   # another protocol version
    ID = 5        # no such message (or one the receiver does not take)
    RANGE = 6     # a value outside its field's range (or not finite)
    SEQUENCE = 7  # not 1..SEQ_WINDOW ahead of the last accepted frame: stale, replayed or forged ahead
    SESSION = 8   # not of the board's session (an old one's, or before the first), or a session start with a
                  # spent challenge


class Failsafe(IntEnum):
    """Why the board's outputs are not (or not only) the ground station's commands, as the telemetry's
    ``failsafe`` reports it (0: flying on the commands)."""

    NONE = 0
    DISARMED = 1       # not armed: no torque
    NO_SETPOINT = 2    # armed, but no valid setpoint since: no torque
    LINK_HOLD = 3      # no valid setpoint for firmware.link_timeout: the last pose held (firmware.link_hold)
    LINK_HOME = 4      # then: the effector ramping to manipulator.home (the gripper keeps its setpoint)
    STATUS = 5         # a library call returned a status other than 0: its outputs zeroed
    GRASP_LOST = 6     # the board's own guard: the tendon's load fell in the aerial grasp


@dataclass(frozen=True)
class Field:
    """One field: name, scalar type, count, unit, meaning and, for numbers, the range a receiver accepts
    (inclusive; floats must be finite)."""

    name: str
    type: str
    count: int
    unit: str
    doc: str
    lo: float = -math.inf
    hi: float = math.inf

    def accepts(self, x) -> bool:
        """x is within the range as a receiver tests it: a float32 field finite and within its bounds
        rounded to float32 (the C side compares with float constants).

        Parameters
        ----------
        x : float or int
            A value as decoded (the field's unit).

        Returns
        -------
        bool
            Accepted.
        """
        if self.type != "f32":
            return self.lo <= x <= self.hi
        lo, hi = (struct.unpack("<f", struct.pack("<f", b))[0] if math.isfinite(b) else b for b in (self.lo, self.hi))
        return math.isfinite(x) and lo <= x <= hi


@dataclass(frozen=True)
class Message:
    """A message: its id, name, direction ("up": ground station to board, "down": board to ground
    station), meaning and fields."""

    id: int
    name: str
    direction: str
    doc: str
    fields: tuple

    @property
    def payload(self) -> struct.Struct:
        """The payload's little-endian layout (packed, no padding)."""
        return struct.Struct("<" + "".join(f"{f.count}{TYPES[f.type][0]}" for f in self.fields))

    @property
    def size(self) -> int:
        """Payload bytes."""
        return self.payload.size


_REASONS = len(Reject)
MESSAGES: tuple[Message, ...] = (
    Message(1, "setpoint", "up", "the manipulator's and the gripper's setpoints and the hybrid state", (
        Field("p_ref", "f32", 3, "m", "effector setpoint in F_m", -1.0, 1.0),
        Field("s_ref", "f32", 1, "m", "gripper actuator setpoint (tendon coordinate)", -0.1, 0.1),
        Field("state", "u8", 1, "-", "hybrid state: 0 free flight, 1 dock, 2 aerial grasp", 0, 2))),
    Message(2, "base_motion", "up", "the UAV's motion at the manipulator's base, in F_m (the tracker's)", (
        Field("g_m", "f32", 3, "m/s^2", "gravity in F_m", -50.0, 50.0),
        Field("a_m", "f32", 3, "m/s^2", "acceleration of the F_m origin, in F_m", -100.0, 100.0),
        Field("omega_m", "f32", 3, "rad/s", "angular velocity of F_m, in F_m", -50.0, 50.0),
        Field("domega_m", "f32", 3, "rad/s^2", "angular acceleration of F_m, in F_m", -500.0, 500.0))),
    Message(3, "gains", "up", "impedance gains of the manipulator and the gripper", (
        Field("K", "f32", 3, "N/m", "manipulator stiffness per axis", 0.0, 1e4),
        Field("D", "f32", 3, "N*s/m", "manipulator damping per axis", 0.0, 1e3),
        Field("K_h", "f32", 1, "N/m", "gripper stiffness", 0.0, 1e5),
        Field("D_h", "f32", 1, "N*s/m", "gripper damping", 0.0, 1e4))),
    Message(4, "arm", "up", "arm (1) or disarm (0) the board's outputs", (
        Field("armed", "u8", 1, "-", "1 arms, 0 disarms", 0, 1),)),
    Message(5, "session", "up", "start a link session: the header's session id (nonzero, fresh) becomes the "
            "board's, its seq the window's start, when the challenge is the board's current one", (
                Field("challenge", "u16", 1, "-", "the board's challenge, as its last telemetry gave it", 1, 65535),)),
    Message(6, "calibration", "up", "the potentiometers' calibration (``link.calibration``): the board takes it "
            "disarmed only, stores it in its EEPROM, reads it back and uses it from then on and after every boot "
            "(each corrected count = gain (count - offset))", (
                Field("offset", "f32", 4, "-", "each channel's offset in ADC counts (joints 1..3, the tendon)",
                      -256.0, 256.0),
                Field("gain", "f32", 4, "-", "each channel's gain (the ideal counts per count read)", 0.5, 2.0))),
    Message(16, "telemetry", "down", "the board's state, once per telemetry period", (
        Field("theta", "f32", 3, "rad", "joint angles"),
        Field("dtheta", "f32", 3, "rad/s", "joint rates"),
        Field("p_e", "f32", 3, "m", "effector position in F_m"),
        Field("tau", "f32", 3, "N*m", "joint torques commanded"),
        Field("s", "f32", 1, "m", "gripper actuator position"),
        Field("tau_m", "f32", 1, "N*m", "gripper motor torque commanded"),
        Field("status", "u8", 1, "-", "the library's last status code (0: ok)"),
        Field("saturation", "u8", 1, "-", "bit k set: output k at its limit"),
        Field("state", "u8", 1, "-", "hybrid state on the board"),
        Field("armed", "u8", 1, "-", "1 when armed"),
        Field("failsafe", "u8", 1, "-", "why the outputs are not the commands (Failsafe, 0: none)"),
        Field("worst_tick", "u32", 1, "cycles", "longest control tick since the last telemetry"),
        Field("overruns", "u16", 1, "-", "ticks that ran over their period"),
        Field("rejected", "u16", _REASONS, "-", "frames rejected, per reason (Reject 1.. in order)"),
        Field("session_id", "u16", 1, "-", "the session the board takes frames of (0: none yet)"),
        Field("challenge", "u16", 1, "-", "the board's challenge: the next session frame must carry it"),
        Field("last_seq", "u16", 1, "-", "the last accepted frame's sequence number"),
        Field("adc", "u16", 4, "counts", "the potentiometers' raw ADC counts (joints 1..3, the tendon)"),
        Field("cal_crc", "u16", 1, "-", "CRC-16/MCRF4XX of the calibration in use as the EEPROM holds it (0: none, "
              "the nominal mapping)"))),
)
BY_ID = {m.id: m for m in MESSAGES}
BY_NAME = {m.name: m for m in MESSAGES}
MAX_PAYLOAD = max(m.size for m in MESSAGES)
# the largest frame on the wire: COBS adds one byte per 254 and the delimiter
MAX_FRAME = HEADER.size + MAX_PAYLOAD + CRC_SIZE + (HEADER.size + MAX_PAYLOAD + CRC_SIZE) // 254 + 2


def next_challenge(x: int) -> int:
    """The board's next challenge after ``x``: one step of the 16-bit xorshift (7, 9, 8), whose period is
    every nonzero value (the generated C runs the same step).

    Parameters
    ----------
    x : int
        The challenge, 1..65535.

    Returns
    -------
    int
        The next one, 1..65535.
    """
    x ^= (x << 7) & 0xFFFF
    x ^= x >> 9
    x ^= (x << 8) & 0xFFFF
    return x


def markdown_table() -> str:
    """The messages as the documentation's tables (one per message, then the reject reasons).

    Returns
    -------
    str
        Markdown.
    """
    out = [f"Protocol version {PROTOCOL_VERSION}. A frame: COBS(header | payload | CRC-16/MCRF4XX) then 0x00; "
           f"header `version u8 | id u8 | session u16 | seq u16 | t_us u32` ({HEADER.size} bytes), little endian; "
           f"the largest frame is {MAX_FRAME} bytes. The board takes its session's frames only, each 1 to "
           f"{SEQ_WINDOW} ahead of the last it took; a `session` frame with the board's current challenge starts "
           "a session.", ""]
    for m in MESSAGES:
        way = "ground station -> board" if m.direction == "up" else "board -> ground station"
        out += [f"### {m.id}: `{m.name}` ({way}, {m.size} bytes)", "", m.doc[0].upper() + m.doc[1:] + ".", "",
                "| field | type | unit | accepted range | meaning |", "|---|---|---|---|---|"]
        for f in m.fields:
            kind = f.type if f.count == 1 else f"{f.type}[{f.count}]"
            rng = "any" if math.isinf(f.lo) and math.isinf(f.hi) else f"[{f.lo:g}, {f.hi:g}]"
            out.append(f"| `{f.name}` | {kind} | {f.unit} | {rng} | {f.doc} |")
        out.append("")
    out += ["### Reject reasons", "", "| code | reason |", "|---|---|"]
    out += [f"| {r.value} | `{r.name}` |" for r in Reject]
    out += ["", "### Fail-safe codes (telemetry `failsafe`)", "", "| code | state |", "|---|---|"]
    out += [f"| {r.value} | `{r.name}` |" for r in Failsafe]
    return "\n".join(out) + "\n"
