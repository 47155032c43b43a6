"""The potentiometers' calibration: raw ADC counts read at two known poses (every joint at its mechanical
stops, the tendon slack and then pulled to a jig of known length) fit each channel's offset and gain, so that
the board's corrected count gain (count - offset) is the ideal one: the count an ideal potentiometer gives
there (its ends at the joint's stops, the tendon's over one spool turn). The board (``calibration`` message)
stores them in its EEPROM as a block of ``BLOCK`` bytes, reads them back, uses them from then on and after
every boot, and reports the CRC of what its EEPROM holds; the ground station checks that CRC against the
block it sent (``flyinghand calibrate``).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from ..params import ADC_LEVELS, FlyingHandError, Params
from .codec import crc16
from .messages import BY_NAME

CHANNELS = ("joint 1", "joint 2", "joint 3", "tendon")
MAGIC = 0xCA1B  # the block's first word: a calibration was stored here
EEPROM_ADDRESS = 16  # the block's place in the EEPROM (address 0 holds the boot counter)
BLOCK = struct.Struct("<H4f4f")  # magic, offset[4], gain[4]; its CRC-16/MCRF4XX follows (little endian)
_OFFSET, _GAIN = (BY_NAME["calibration"].fields[k] for k in (0, 1))


class CalibrationError(FlyingHandError):
    """A calibration that cannot be right (a channel that does not move between the poses, or a fit outside
    the ranges the board takes): exit 2, naming the channel and its counts."""

    exit_code = 2


@dataclass(frozen=True)
class Pose:
    """A calibration pose: what to set by hand and the ideal count of each channel there."""

    name: str
    instruction: str
    ideal: tuple  # counts, joints 1..3 and the tendon


def ideal_count(lo: float, hi: float, x: float) -> float:
    """The count an ideal sensor over [lo, hi] gives at x, as the firmware reads a count c: lo + (c + 1/2) step.

    Parameters
    ----------
    lo, hi : float
        The sensor's range (its unit).
    x : float
        The quantity (its unit).

    Returns
    -------
    float
        Counts (-1/2 at lo: the count 0's low edge).
    """
    return (x - lo) / ((hi - lo) / ADC_LEVELS) - 0.5


def poses(params: Params, jig: float) -> tuple:
    """The two poses: every joint at its lower stop and the tendon slack, then every joint at its upper stop
    and the tendon pulled to the jig.

    Parameters
    ----------
    params : Params
        The parameter set (``manipulator.theta_min``, ``theta_max``, ``gripper.motor_pulley``).
    jig : float
        The tendon's excursion the jig holds (m), within one spool turn.

    Returns
    -------
    tuple of Pose
        The poses in order.
    """
    d, turn = params.manipulator, 2 * math.pi * params.gripper.motor_pulley
    if not 0 < jig < turn:
        raise CalibrationError(f"--jig {jig:g}: the tendon's jig must hold it within one spool turn, (0, {turn:.4g}) "
                               "m (2 pi gripper.motor_pulley)")
    lo = (ideal_count(d.theta_min, d.theta_max, d.theta_min),) * 3 + (ideal_count(0.0, turn, 0.0),)
    hi = (ideal_count(d.theta_min, d.theta_max, d.theta_max),) * 3 + (ideal_count(0.0, turn, jig),)
    return (Pose("lower stops", f"every joint at its lower stop (theta_min = {d.theta_min:g} rad), the tendon slack "
                 "(s = 0)", lo),
            Pose("upper stops", f"every joint at its upper stop (theta_max = {d.theta_max:g} rad), the tendon pulled "
                 f"to the jig (s = {jig:g} m)", hi))


def fit(raw: list, ideal: list) -> tuple[list, list]:
    """Each channel's offset and gain from its counts at the poses: gain (raw - offset) = ideal, exactly
    through two poses, by least squares through more.

    Parameters
    ----------
    raw : list of sequences of 4
        The mean raw counts at each pose.
    ideal : list of sequences of 4
        The ideal counts there (``Pose.ideal``).

    Returns
    -------
    (list of 4, list of 4)
        offset (counts) and gain (-) per channel.

    Raises
    ------
    CalibrationError
        A channel that moved less than a tenth of what it should, one at an end of the ADC's range (it
        saturates: the pose cannot be read), or a fit outside the board's ranges.
    """
    offsets, gains = [], []
    for k, name in enumerate(CHANNELS):
        r = [float(p[k]) for p in raw]
        i = [float(p[k]) for p in ideal]
        n = len(r)
        mr, mi = sum(r) / n, sum(i) / n
        srr = sum((x - mr) ** 2 for x in r)
        sri = sum((x - mr) * (y - mi) for x, y in zip(r, i))
        span_r, span_i = max(r) - min(r), max(i) - min(i)
        if srr == 0 or span_r < 0.1 * span_i:
            seen = ", ".join(f"{x:.1f}" for x in r)
            raise CalibrationError(f"{name}: its counts moved {span_r:.3g} between the poses ({seen}), against "
                                   f"{span_i:.4g} for an ideal sensor: is it wired and free to move?")
        ends = [x for x in r if x < 0.5 or x > ADC_LEVELS - 1.5]
        if ends:
            raise CalibrationError(f"{name}: it reads {ends[0]:.1f} counts at a pose, the end of the ADC's range: "
                                   "the sensor saturates there, so the pose cannot be read (turn the potentiometer "
                                   "on its shaft so that both poses fall inside its travel)")
        g = sri / srr
        off = mr - mi / g
        if not (_GAIN.lo <= g <= _GAIN.hi and _OFFSET.lo <= off <= _OFFSET.hi):
            raise CalibrationError(f"{name}: the fit gives gain {g:.4g} and offset {off:.4g} counts (counts "
                                   f"{', '.join(f'{x:.1f}' for x in r)} at the poses); the board takes a gain in "
                                   f"[{_GAIN.lo:g}, {_GAIN.hi:g}] and an offset in [{_OFFSET.lo:g}, {_OFFSET.hi:g}]: "
                                   "is the sensor the one the firmware expects?")
        offsets.append(off)
        gains.append(g)
    return offsets, gains


def block_crc(offset, gain) -> int:
    """The CRC-16/MCRF4XX the board reports for this calibration: of its EEPROM block (magic, the offsets and
    the gains as float32), as the board computes it over what it reads back.

    Parameters
    ----------
    offset, gain : sequence of 4
        The calibration (counts, -).

    Returns
    -------
    int
        The CRC.
    """
    return crc16(BLOCK.pack(MAGIC, *[float(x) for x in offset], *[float(x) for x in gain]))


def calibrate(io, params: Params, jig: float, samples: int = 10, prompt=None, timeout: float = 3.0) -> dict:
    """The calibration procedure over a link to the board: at each pose (``poses``: set by hand, ``prompt``
    waiting for it), the mean of ``samples`` telemetry frames' raw counts; the fit (``fit``); the block sent;
    the board's telemetry waited for until its ``cal_crc`` is the block's (stored, read back and in use).

    Parameters
    ----------
    io : object
        The link: ``send(name, **values)`` sends a message; ``telemetry(n, timeout)`` returns the values of the
        next n telemetry frames (fewer when the timeout (s) passes); ``now()`` the link's clock (s).
    params : Params
        The parameter set (the joints' stops, the spool).
    jig : float
        The tendon's excursion at the second pose (m).
    samples : int, default 10
        Telemetry frames averaged at each pose.
    prompt : callable, optional
        Called with each Pose before its counts are read (waits for the user; the simulated bench sets it).
    timeout : float, default 3.0
        s to wait for the frames of a pose and for the stored calibration.

    Returns
    -------
    dict
        ``poses`` (names), ``raw`` (counts per pose and channel), ``ideal``, ``offset``, ``gain``, ``crc``.

    Raises
    ------
    CalibrationError
        The board armed, too few frames, or a fit that cannot be right (exit 2); the board not storing it
        (exit 8, ``CalibrationNotStored``).
    """
    ps = poses(params, jig)
    raw = []
    for pose in ps:
        if prompt is not None:
            prompt(pose)
        got = io.telemetry(samples, timeout)
        if len(got) < samples:
            raise CalibrationNotStored(f"{pose.name}: {len(got)} telemetry frames in {timeout:g} s, {samples} "
                                       "needed: is the board talking?")
        if any(v["armed"] for v in got):
            raise CalibrationError("the board is armed: disarm it (it takes a calibration disarmed only)")
        raw.append([sum(v["adc"][k] for v in got) / len(got) for k in range(len(CHANNELS))])
    offset, gain = fit(raw, [p.ideal for p in ps])
    want = block_crc(offset, gain)
    io.send("calibration", offset=offset, gain=gain)
    end = io.now() + timeout
    last = None
    while io.now() < end:
        for v in io.telemetry(1, max(end - io.now(), 0.0)):
            last = v["cal_crc"]
            if last == want:
                return {"poses": [p.name for p in ps], "raw": raw, "ideal": [list(p.ideal) for p in ps],
                        "offset": offset, "gain": gain, "crc": want}
    raise CalibrationNotStored(f"the board did not report the calibration stored in {timeout:g} s (its cal_crc "
                               f"{last if last is not None else 'not heard'}, the block's {want}): it takes one "
                               "disarmed, in a session; try again")


class CalibrationNotStored(FlyingHandError):
    """The board did not answer the calibration, or did not store it: exit 8."""

    exit_code = 8

