"""A ``Link`` over a serial port (pyserial: a USB-serial adapter, a WiFi module's serial bridge, a pty)
and the stream of a mission's messages through it with the telemetry logged.
"""

from __future__ import annotations

import time

from ..extras import require
from .codec import Decoder, Frame, encode
from .messages import BAUD, BY_NAME, Reject


class Link:
    """The ground station's end: frames out with their own sequence numbers and clock, frames in through
    a ``Decoder`` (rejected ones counted by reason).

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
        self.seq = 0
        self.t0 = time.monotonic()

    def send(self, name: str, **values) -> bytes:
        """Send one message now (the next sequence number, the link's clock in us).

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
        self.seq = (self.seq + 1) & 0xFFFF
        frame = encode(name, self.seq, int((time.monotonic() - self.t0) * 1e6), **values)
        self.serial.write(frame)
        return frame

    def receive(self) -> list[Frame]:
        """The frames that arrived and were accepted since the last call (never blocks).

        Returns
        -------
        list of Frame
            In arrival order.
        """
        n = self.serial.in_waiting
        return self.decoder.feed(self.serial.read(n)) if n else []

    def close(self) -> None:
        """Close the port."""
        self.serial.close()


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


def stream(link: Link, messages: list, status=None, speed: float = 1.0) -> list[list]:
    """Send ``messages`` ((time s, name, values), ``sim.stream.ground_station_messages``) at their times
    (``speed`` times real time), collecting the telemetry that comes back.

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

    Returns
    -------
    list of list
        The telemetry rows (``telemetry_row``).
    """
    rows, start, last_status = [], time.monotonic(), 0.0
    total = messages[-1][0] if messages else 0.0
    board = [None]

    def collect():
        now = (time.monotonic() - start) * speed
        for f in link.receive():
            if f.message.name == "telemetry":
                rows.append(telemetry_row(now, f))
                board[0] = f.values
        return now

    for i, (t, name, values) in enumerate(messages):
        while (now := collect()) < t:
            time.sleep(min(0.001, (t - now) / speed))
        link.send(name, **values)
        if status is not None and now - last_status >= 0.1:
            last_status = now
            status(now, total, i + 1, len(rows), sum(link.decoder.rejected[r] for r in Reject), board[0])
    end = time.monotonic() + 0.2          # the last telemetry in flight
    while time.monotonic() < end:
        collect()
        time.sleep(0.005)
    return rows
