"""The ground station's end of a link session (``link.messages``: the board takes the frames of its current
session only): a session id of its own, its frames numbered in turn, and the session start that answers the
board's challenge. ``Link`` (the serial port) and the processor-in-the-loop's ground station both send
through one."""

from __future__ import annotations

import secrets

from .codec import encode


class Station:
    """The ground station's session: its id (0 before the first start), the last sequence number it sent
    and the challenge its last start answered.

    Parameters
    ----------
    draw : callable, optional
        () -> int in 1..65535, the next session id; ``secrets`` by default (a restarted station cannot
        guess the id it had, nor can anyone else).
    """

    def __init__(self, draw=None):
        self._draw = draw or (lambda: secrets.randbelow(0xFFFF) + 1)
        self.id = 0
        self.seq = 0
        self.answered: int | None = None     # the challenge the last start carried

    def start(self, challenge: int, t_us: int) -> bytes:
        """A session start answering the board's ``challenge``: a fresh id (not the last one), the next
        sequence number the window's start.

        Parameters
        ----------
        challenge : int
            The board's challenge (its telemetry's ``challenge``), 1..65535.
        t_us : int
            The station's clock (us).

        Returns
        -------
        bytes
            The ``session`` frame.
        """
        new = self._draw()
        while new == self.id or not 1 <= new <= 0xFFFF:
            new = self._draw()
        self.id, self.answered = new, challenge
        return self.frame("session", t_us, challenge=challenge)

    def frame(self, name: str, t_us: int, **values) -> bytes:
        """The session's next frame of message ``name``.

        Parameters
        ----------
        name : str
            The message.
        t_us : int
            The station's clock (us), wrapped to 32 bits.
        **values
            Its fields.

        Returns
        -------
        bytes
            The frame with its delimiter.
        """
        self.seq = (self.seq + 1) & 0xFFFF
        return encode(name, self.seq, t_us & 0xFFFFFFFF, self.id, **values)

    def must_start(self, telemetry: dict) -> bool:
        """Whether the board's telemetry asks for a (new) session start: this station has none yet, or the
        board takes another session (its reset, another station), and it shows a challenge this station
        has not answered yet.

        Parameters
        ----------
        telemetry : dict
            A telemetry frame's values.

        Returns
        -------
        bool
            Start a session with its challenge.
        """
        return (self.id == 0 or telemetry["session_id"] != self.id) and telemetry["challenge"] != self.answered
