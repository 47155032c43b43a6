"""A ``Link`` over a serial port (pyserial: a USB-serial adapter, a WiFi module's serial bridge, a pty)
and the stream of a mission's messages through it with the telemetry logged.
"""

from __future__ import annotations

import time

from ..extras import require
from ..params import FlyingHandError
from .codec import Decoder, Frame, decode, encode
from .messages import BAUD, BY_NAME, Reject
from .session import Station

# s the ground station waits for the board's first telemetry after opening the port: the Mega resets when
# its port opens (DTR), its bootloader waits about 1 s, the firmware then sends telemetry every few ticks
BOOT_TIMEOUT = 5.0


class BoardSilent(FlyingHandError):
    """The board did not answer on the link (no valid telemetry), or the line was lost: exit 8, what was
    received written first."""
    exit_code = 8


class LineLost(BoardSilent):
    """The port hung up or failed while streaming (exit 8)."""


class Link:
    """The ground station's end: frames out in its session (``session.Station``: its id, its sequence
    numbers) with its clock, frames in through a ``Decoder`` (rejected ones counted by reason).

    Parameters
    ----------
    port : str
        A device (/dev/ttyUSB0, COM3), a pty, or a pyserial URL (``loop://``, ``socket://host:port``).
    baud : int, default 115200
        Baud rate.
    """

    def __init__(self, port: str, baud: int = BAUD):
        serial = require("serial", "the serial link")

        self.serial = serial.serial_for_url(port, baudrate=baud, timeout=0, write_timeout=1.0)
        self.decoder = Decoder()
        self.station = Station()
        self.t0 = time.monotonic()
        self.pending: list[Frame] = []     # frames received and looked at, not yet handed out
        self.log = None                    # an McapLog (``link.mcap_log``): every frame both ways, when set

    def send(self, name: str, **values) -> bytes:
        """Send one message now (the session's next sequence number, the link's clock in us).

        Parameters
        ----------
        name : str
            The message.
        **values
            Its fields.

        Returns
        -------
        bytes
            The frame sent.
        """
        t = time.monotonic() - self.t0
        return self._write(t, self.station.frame(name, int(t * 1e6), **values))

    def start_session(self, challenge: int) -> bytes:
        """Send a session start answering the board's ``challenge`` (``session.Station.start``).

        Parameters
        ----------
        challenge : int
            The board's challenge, from its telemetry.

        Returns
        -------
        bytes
            The frame sent.
        """
        t = time.monotonic() - self.t0
        return self._write(t, self.station.start(challenge, int(t * 1e6)))

    def _write(self, t: float, frame: bytes) -> bytes:
        self.serial.write(frame)
        if self.log is not None:
            self.log.frame(t, "up", frame[:-1], decode(frame[:-1]))
        return frame

    def receive(self) -> list[Frame]:
        """The frames that arrived and were accepted since the last call (never blocks).

        Returns
        -------
        list of Frame
            In arrival order.
        """
        n = self.serial.in_waiting
        new = self.decoder.feed(self.serial.read(n)) if n else []
        if self.log is not None:
            t = time.monotonic() - self.t0
            for f in new:   # an accepted frame's bytes are its encoding again: the codec is one-to-one
                self.log.frame(t, "down", encode(f.message.name, f.seq, f.t_us, f.session, **f.values)[:-1], f)
        out, self.pending = self.pending + new, []
        return out

    def close(self) -> None:
        """Close the port."""
        self.serial.close()

    def heard(self) -> str:
        """What came in so far, for an error line: bytes and frames rejected by reason."""
        rej = {r.name.lower(): n for r, n in self.decoder.rejected.items() if n}
        return (f"{self.decoder.received:,} bytes received, "
                + (", ".join(f"{n} rejected ({r})" for r, n in rej.items()) if rej else "no frame rejected"))


def wait_for_board(link: Link, port: str, timeout: float = BOOT_TIMEOUT) -> Frame:
    """The board's first telemetry frame of this station's session, after the port opened: its heartbeat
    (the board has booted and speaks the protocol) answered with a session start (its challenge), until a
    telemetry frame says the board takes the session. The frames received stay the link's
    (``Link.pending``) for the stream to log. Raises BoardSilent (exit 8) naming what came instead.

    Parameters
    ----------
    link : Link
        The open link.
    port : str
        Its name, for the error line.
    timeout : float, default BOOT_TIMEOUT
        s.

    Returns
    -------
    Frame
        The telemetry frame of the session.
    """
    end = time.monotonic() + timeout
    seen: list = []
    heard = None
    while time.monotonic() < end:
        frames = _receive(link, 0.0)
        seen += frames
        for f in frames:
            if f.message.name != "telemetry":
                continue
            heard = f
            if link.station.id and f.values["session_id"] == link.station.id:
                link.pending = seen + link.pending      # every frame is still the stream's to log
                return f
            if link.station.must_start(f.values):
                link.start_session(f.values["challenge"])
        time.sleep(0.005)
    link.pending = seen + link.pending
    if heard is not None:
        raise BoardSilent(f"--port {port}: the board answers but did not take this station's session in "
                          f"{timeout:g} s ({link.heard()}; its last telemetry: session {heard.values['session_id']},"
                          f" challenge {heard.values['challenge']}): is another ground station talking to it?")
    raise BoardSilent(f"--port {port}: no telemetry from the board in {timeout:g} s ({link.heard()}): is it "
                      f"powered, flashed with the flight firmware (flyinghand arduino) and at {link.serial.baudrate} "
                      "baud?")


def _receive(link: Link, now: float) -> list[Frame]:
    """``link.receive()``, a failing port raised as LineLost (exit 8)."""
    try:
        return link.receive()
    except (OSError, ValueError) as e:           # serial.SerialException is an OSError; a closed port ValueError
        raise LineLost(f"the port hung up at t = {now:.2f} s ({e.strerror or e if isinstance(e, OSError) else e})"
                       ) from None


TELEMETRY_COLUMNS = ["t_s", "seq", "t_us"] + [
    f"{f.name}_{i}" if f.count > 1 else f.name for f in BY_NAME["telemetry"].fields for i in range(f.count)]


def telemetry_row(t: float, f: Frame) -> list:
    """One CSV row of a telemetry frame: the ground station's time (s), its header, its fields flat.

    Parameters
    ----------
    t : float
        Received at (s, the stream's clock).
    f : Frame
        A telemetry frame.

    Returns
    -------
    list
        In ``TELEMETRY_COLUMNS`` order.
    """
    row = [f"{t:.4f}", f.seq, f.t_us]
    for fld in f.message.fields:
        v = f.values[fld.name]
        row += list(v) if fld.count > 1 else [v]
    return row


def stream(link: Link, messages: list, status=None, speed: float = 1.0, sink=None) -> list[list]:
    """Send ``messages`` ((time s, name, values), ``sim.stream.ground_station_messages``) at their times
    (``speed`` times real time), collecting the telemetry that comes back, each row handed to ``sink`` as it
    arrives. Ctrl-C, or a port that hangs up or fails, ends the stream: the board is disarmed where the line
    still takes it, every row received has gone to ``sink``, and KeyboardInterrupt or LineLost (exit 8) is
    raised. A board that answered nothing during the stream is BoardSilent (exit 8).

    Parameters
    ----------
    link : Link
        The open link.
    messages : list
        (time s, message name, values), in time order.
    status : callable, optional
        Called about ten times a second with (t s, total s, frames sent, telemetry frames, rejected, the
        last telemetry's values or None).
    speed : float, default 1.0
        Replay speed.
    sink : callable, optional
        Called with each telemetry row (``telemetry_row``) as it arrives.

    Returns
    -------
    list of list
        The telemetry rows.
    """
    rows, start, last_status = [], time.monotonic(), 0.0
    total = messages[-1][0] if messages else 0.0
    board = [None]

    def collect():
        now = (time.monotonic() - start) * speed
        for f in _receive(link, now):
            if f.message.name == "telemetry":
                rows.append(telemetry_row(now, f))
                board[0] = f.values
                if link.station.must_start(f.values):      # the board reset, or another station took it
                    link.start_session(f.values["challenge"])
                if sink is not None:
                    sink(rows[-1])
        return now

    def disarm():
        try:
            link.send("arm", armed=0)
            link.serial.flush()
        except (OSError, ValueError):     # the line is gone: nothing more can reach the board
            pass

    try:
        for i, (t, name, values) in enumerate(messages):
            while (now := collect()) < t:
                time.sleep(min(0.001, (t - now) / speed))
            try:
                link.send(name, **values)
            except (OSError, ValueError) as e:
                raise LineLost(f"the port failed at t = {now:.2f} s, sending {name} ({e})") from None
            if status is not None and now - last_status >= 0.1:
                last_status = now
                status(now, total, i + 1, len(rows), sum(link.decoder.rejected[r] for r in Reject), board[0])
        end = time.monotonic() + 0.2          # the last telemetry in flight
        while time.monotonic() < end:
            collect()
            time.sleep(0.005)
    except (KeyboardInterrupt, LineLost):
        disarm()
        raise
    if messages and not rows:
        raise BoardSilent(f"the board sent no telemetry during the {total:g} s stream ({link.heard()})")
    return rows
