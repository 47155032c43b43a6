"""The firmware in the loop, cycle by cycle: simavr runs the flight firmware in lock-step with the plant.

``LockStep`` drives the simavr harness in its lock-step mode: each step sets the ADC's inputs, runs the
firmware to the next tick's end and reads the motor outputs (PWM duty and direction pins), the tick's
cycles and the board's state, and the serial bytes both ways.
"""

from __future__ import annotations

import subprocess
from dataclasses import dataclass
from pathlib import Path

from ..codegen.toolchain import ToolchainError
from ..params import FlyingHandError

# the ATmega2560's PWM outputs as the Arduino Mega's analogWrite drives them: pin -> (TCCRnA, its COMnx1
# bit, OCRnxL, PORT, bit), data-space addresses from avr-libc's iomxx0_1.h, pins from the core's mega variant
MEGA_PWM = {2: (0x90, 5, 0x9A, 0x2E, 4), 3: (0x90, 3, 0x9C, 0x2E, 5), 5: (0x90, 7, 0x98, 0x2E, 3),
            6: (0xA0, 7, 0xA8, 0x102, 3), 7: (0xA0, 5, 0xAA, 0x102, 4), 8: (0xA0, 3, 0xAC, 0x102, 5)}

# digital pins 22..29 are PORTA's bits 0..7
MEGA_PORTA, MEGA_PORTA_PINS = 0x22, range(22, 30)


@dataclass


class Step:
    """What the firmware did in one lock-step: the cycle reached, each PWM pin's duty (0..255), each
    digital pin's level, the bytes it sent on UART0 and the ticks it marked (start, cycles, GPIOR1)."""
    cycle: int
    duty: dict
    level: dict
    uart: bytes
    ticks: list


class LockStep:
    """A firmware running in simavr that advances on request (the harness's ``--lockstep`` mode): each
    ``step`` sets the ADC inputs, queues bytes on UART0's receiver and runs the firmware up to a cycle,
    cycle-exact, with no throttling to the wall clock.

    Parameters
    ----------
    elf : Path
        The firmware.
    harness : Path
        The simavr harness (``build_harness``).
    pwm_pins : sequence of int
        The Arduino Mega pins whose PWM duty is read (``MEGA_PWM``).
    digital_pins : sequence of int
        Digital pins whose level is read (22..29).
    vcc : float, default 5.0
        The supply and ADC reference (V).
    eeprom : Path, optional
        The board's EEPROM (4,096 bytes) loaded from it when it exists and written back to it when the run
        ends (the harness's ``--eeprom``); erased at each run without.
    """

    def __init__(self, elf: Path, harness: Path, pwm_pins=(), digital_pins=(), vcc: float = 5.0,
                 eeprom: Path | None = None):
        bad = [p for p in pwm_pins if p not in MEGA_PWM] + [p for p in digital_pins if p not in MEGA_PORTA_PINS]
        if bad:
            raise FlyingHandError(f"pins {bad}: the lock-step reads PWM on {sorted(MEGA_PWM)} and levels on "
                                  f"{MEGA_PORTA_PINS.start}..{MEGA_PORTA_PINS.stop - 1} of the Arduino Mega")
        self.pwm_pins, self.digital_pins = tuple(pwm_pins), tuple(digital_pins)
        cmd = [str(harness), "--uart", "--lockstep", "--vcc", str(int(round(vcc * 1000)))]
        for pin in self.pwm_pins:
            cmd += ["--pwm", ":".join(f"{v:x}" for v in MEGA_PWM[pin])]
        if self.digital_pins:
            cmd += ["--port", f"{MEGA_PORTA:x}"]
        if eeprom is not None:
            cmd += ["--eeprom", str(eeprom)]
        cmd.append(str(elf))
        self._p = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                   text=True, bufsize=1)
        self._read("ready")
        self.cycle = 0

    def _read(self, head: str) -> str:
        while True:
            line = self._p.stdout.readline()
            if not line:
                err = self._p.stderr.read().strip() if self._p.poll() is not None else ""
                raise ToolchainError(f"the simavr lock-step ended: {err or 'no output'}")
            if line.startswith(head):          # simavr's loader prints "Loaded ..." lines first
                return line

    def step(self, cycle: int, adc_mv, rx: bytes = b"") -> Step:
        """Run the firmware up to ``cycle`` with the four ADC channels at ``adc_mv`` and ``rx`` queued.

        Parameters
        ----------
        cycle : int
            The CPU cycle to run to.
        adc_mv : sequence of 4 numbers
            ADC0..ADC3 (mV).
        rx : bytes
            Bytes for UART0's receiver, sent after those still queued at the firmware's baud rate.

        Returns
        -------
        Step
            What the firmware did.
        """
        mv = " ".join(f"{min(max(float(v), 0.0), 65535.0):.3f}" for v in adc_mv)
        self._p.stdin.write(f"step {int(cycle)} {mv} {rx.hex() or '-'}\n")
        self._p.stdin.flush()
        f = self._read("out ").split()
        self.cycle = int(f[1])
        k = 2 + len(self.pwm_pins)
        duty = dict(zip(self.pwm_pins, map(int, f[2:k])))
        level = {}
        if self.digital_pins:
            porta = int(f[k])
            level = {p: (porta >> (p - MEGA_PORTA_PINS.start)) & 1 for p in self.digital_pins}
            k += 1
        uart = b"" if f[k] == "-" else bytes.fromhex(f[k])
        n = int(f[k + 1])
        v = list(map(int, f[k + 2:k + 2 + 3 * n]))
        return Step(self.cycle, duty, level, uart, [tuple(v[3 * j:3 * j + 3]) for j in range(n)])

    def close(self) -> None:
        """End the run (the harness exits)."""
        if self._p.poll() is None:
            try:
                self._p.stdin.write("quit\n")
                self._p.stdin.flush()
                self._p.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                self._p.kill()
        for f in (self._p.stdin, self._p.stdout, self._p.stderr):
            f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
