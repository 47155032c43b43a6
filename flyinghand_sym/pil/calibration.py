"""The calibration procedure (``link.calibration.calibrate``) against the flight firmware in simavr: the
bench's poses set on the potentiometers (their offset and scale errors the faults'), the ground station's
session on the board's UART, and the board's EEPROM kept in a file across runs, as across a real board's
resets (``pil.lockstep.LockStep``'s ``eeprom``)."""

from __future__ import annotations

import tempfile
from pathlib import Path

from ..codegen import avr
from ..link import codec
from ..link.session import Station
from ..params import FlyingHandError, Params
from .board import Faults, board_lockstep, pot_mv

STEP_S = 0.004  # s: one lock-step


class SimulatedBench:
    """The board on the bench, in simavr: the io ``calibrate`` talks through, its poses set by ``set_pose``.

    Parameters
    ----------
    params : Params
        The parameter set (the firmware is built from it).
    faults : Faults
        The potentiometers' errors (``sensor_offset_mv``, ``sensor_scale``).
    eeprom : Path
        The board's EEPROM file (loaded when it exists, written when ``close`` ends the run).
    """

    def __init__(self, params: Params, faults: Faults, eeprom: Path):
        avr.require_tools(sketch=True)
        self.params, self.faults = params, faults
        self._tmp = tempfile.TemporaryDirectory()
        tmp = Path(self._tmp.name)
        self._ls = board_lockstep(params, tmp, eeprom)
        d = params.manipulator
        self.mv = pot_mv(params, [0.5 * (d.theta_min + d.theta_max)] * 3, 0.0, faults)
        self.t, self._out, self._tel = 0.0, b"", []
        self.decoder = codec.Decoder()
        self.station = Station(lambda: 0x0C0C)
        first = self.telemetry(1, 0.5)        # the board's heartbeat: its challenge; then the session
        if not first:
            raise FlyingHandError("the firmware in simavr sent no telemetry in 0.5 s")
        self._out += self.station.start(first[0]["challenge"], int(self.t * 1e6))
        while not any(v["session_id"] == self.station.id for v in self.telemetry(1, 0.5)):
            if self.t > 2.0:
                raise FlyingHandError("the firmware in simavr did not take the bench's session")

    def set_pose(self, pose, jig: float) -> None:
        """Put the joints and the tendon at a calibration pose (``link.calibration.poses``'s first: the lower
        stops and the tendon slack; its second: the upper stops and the tendon at the jig).

        Parameters
        ----------
        pose : Pose
            The pose.
        jig : float
            The tendon at the second pose (m).
        """
        d = self.params.manipulator
        upper = pose.name == "upper stops"
        self.mv = pot_mv(self.params, [d.theta_max if upper else d.theta_min] * 3, jig if upper else 0.0,
                         self.faults)

    def send(self, name: str, **values) -> None:
        """Queue a message of the bench's session for the next step.

        Parameters
        ----------
        name : str
            The message.
        **values
            Its fields.
        """
        self._out += self.station.frame(name, int(self.t * 1e6), **values)

    def now(self) -> float:
        """The bench's clock: simulated time (s)."""
        return self.t

    def telemetry(self, n: int, timeout: float) -> list:
        """Run the board until n telemetry frames came (or ``timeout`` s of simulated time passed).

        Parameters
        ----------
        n : int
            Frames.
        timeout : float
            s.

        Returns
        -------
        list of dict
            Their values.
        """
        got, end = [], self.t + timeout
        while len(got) < n and self.t < end:
            self.t += STEP_S
            step = self._ls.step(int(round(self.t * 16e6)), self.mv, self._out)
            self._out = b""
            got += [f.values for f in self.decoder.feed(step.uart) if f.message.name == "telemetry"]
        return got[:n] if len(got) >= n else got

    def close(self) -> None:
        """End the run: the EEPROM written to its file."""
        self._ls.close()
        self._tmp.cleanup()
