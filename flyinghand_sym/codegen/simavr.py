"""simavr: a firmware run on a simulated ATmega2560, through the harness (``templates/simavr_harness.c``,
built with the host compiler and linked with libsimavr).

- ``run_harness``: the calls a firmware marks on GPIOR0, with their cycles, peak stack and GPIOR1 bytes;
- ``run_sketch`` / ``run_firmware``: a sketch run with ADC inputs, its Serial output (and a flight
  firmware's ticks and state).
"""

from __future__ import annotations

import hashlib
import os
import re
import subprocess
import tempfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .toolchain import SIMAVR_INCLUDE, ToolchainError, require_tools, run_tool


def run_harness(harness: Path, elf: Path, stream: bytes = b"", timeout: float = 600) -> list[tuple[int, int, bytes]]:
    """Run a firmware in the simavr harness and read its calls.

    Parameters
    ----------
    harness : Path
        The harness (``build_harness``).
    elf : Path
        A firmware that marks each call on GPIOR0 (1 before, 2 after) and writes its results to GPIOR1.
    stream : bytes
        Bytes the firmware reads from GPIOR2.
    timeout : float
        Wall-clock limit (s).

    Returns
    -------
    list of (int, int, bytes)
        Per call: cycles, peak stack (bytes) and the bytes written. Raises ToolchainError.
    """
    r = subprocess.run([str(harness), str(elf)], input=stream, capture_output=True, timeout=timeout)
    if r.returncode != 0:
        raise ToolchainError(f"simavr run failed: {r.stderr.decode(errors='replace').strip()}")
    calls = []
    for line in r.stdout.decode().splitlines():
        m = re.match(r"call (\d+) cycles (\d+) stack (\d+) out ?(.*)", line)
        if m:
            calls.append((int(m.group(2)), int(m.group(3)), bytes(int(h, 16) for h in m.group(4).split())))
    return calls


def build_harness(out: Path) -> Path:
    """The simavr harness (``templates/simavr_harness.c``) built with the host compiler, cached by its digest.

    Parameters
    ----------
    out : Path
        Where the executable goes.

    Returns
    -------
    Path
        The executable: ``harness firmware.elf < input`` prints one line per call (cycles, peak stack, bytes).
    """
    require_tools()
    src = resources.files("flyinghand_sym").joinpath("codegen/templates/simavr_harness.c").read_text()
    digest = hashlib.sha256(src.encode()).hexdigest()[:16]
    exe = out / f"fh_simavr_{digest}"
    if not exe.exists():
        out.mkdir(parents=True, exist_ok=True)
        c = out / "simavr_harness.c"
        c.write_text(src)
        # <simavr/sim_avr.h>: the folder above SIMAVR_INCLUDE (the system's own when it is /usr/include/simavr)
        run_tool([os.environ.get("CC", "gcc"), "-O2", "-w", f"-I{SIMAVR_INCLUDE.parent}", "-o", str(exe), str(c),
              "-lsimavr"], "building the simavr harness")
    return exe


def run_sketch(elf: Path, harness: Path, seconds: float, adc_mv: dict[int, int]) -> str:
    """Run a sketch ELF in simavr for ``seconds`` of simulated time; returns its Serial output.

    Parameters
    ----------
    elf : Path
        The sketch's firmware.
    harness : Path
        The simavr harness.
    seconds : float
        Simulated time (s).
    adc_mv : dict of int to int
        ADC channel -> the millivolts it reads.

    Returns
    -------
    str
        What the sketch printed on Serial.
    """
    return run_firmware(elf, harness, seconds, adc_mv).uart.decode(errors="replace")


@dataclass


class FirmwareRun:
    """What a firmware did in simavr: the bytes it sent on UART0 and, for each tick it marked, its start, its
    cycles and the byte it left in GPIOR1."""
    uart: bytes
    tick_start: np.ndarray   # cycle at each tick's start
    tick_cycles: np.ndarray  # cycles from each tick's start marker to its end marker
    tick_flags: np.ndarray   # GPIOR1 at each tick's end


def run_firmware(elf: Path, harness: Path, seconds: float, adc_mv: dict[int, int],
                 rx: list[tuple[float, bytes]] = ()) -> FirmwareRun:
    """Run a firmware ELF in simavr for ``seconds`` of simulated time with bytes arriving on its UART0.

    Parameters
    ----------
    elf : Path
        The firmware.
    harness : Path
        The simavr harness (``build_harness``).
    seconds : float
        Simulated time (s).
    adc_mv : dict of int to int
        ADC channel -> the millivolts it reads.
    rx : list of (float, bytes)
        (time s, bytes): each burst queued on UART0's receiver from that time on, in order, at the
        firmware's baud rate.

    Returns
    -------
    FirmwareRun
        Its UART0 output and the cycles of every tick it marked on GPIOR0.
    """
    f_cpu = 16e6
    with tempfile.TemporaryDirectory() as tmp:
        rx_file, ticks_file = Path(tmp) / "rx.txt", Path(tmp) / "ticks.txt"
        rx_file.write_text("".join(f"{int(round(t * f_cpu))} {b.hex()}\n" for t, b in rx if b))
        cmd = [str(harness), "--uart", "--cycles", str(int(seconds * f_cpu)), "--rx", str(rx_file),
               "--ticks", str(ticks_file)]
        for ch, mv in adc_mv.items():
            cmd += ["--adc", f"{ch}={mv}"]
        cmd.append(str(elf))
        r = subprocess.run(cmd, capture_output=True, timeout=1800)
        if r.returncode != 0:
            raise ToolchainError(f"simavr firmware run failed: {r.stderr.decode(errors='replace').strip()}")
        rows = np.loadtxt(ticks_file, dtype=np.int64, ndmin=2) if ticks_file.stat().st_size else np.zeros((0, 3), int)
    out = r.stdout
    # simavr's ELF loader reports the sections it loaded on stdout before the firmware runs
    while out.startswith(b"Loaded "):
        out = out[out.index(b"\n") + 1:] if b"\n" in out else b""
    return FirmwareRun(out, rows[:, 0], rows[:, 1], rows[:, 2])


def boot_challenge(elf: Path, harness: Path, adc_mv: dict[int, int]) -> int:
    """The flight firmware's first link challenge (``link.messages``: a session start must carry it): the
    firmware run alone (150 ms, longer for a slow loop), its first telemetry frame read. A simulated board
    boots the same way every time (the same EEPROM, inputs and cycle counts), so a stream made in advance
    can start its session with it.

    Parameters
    ----------
    elf : Path
        The flight firmware.
    harness : Path
        The simavr harness (``build_harness``).
    adc_mv : dict of int to int
        ADC channel -> the millivolts it reads (they seed the challenge).

    Returns
    -------
    int
        The challenge, 1..65535.
    """
    from ..link import codec

    for seconds in (0.15, 0.6, 2.4):            # a slow loop sends its first telemetry later
        run = run_firmware(elf, harness, seconds, adc_mv)
        tel = [f for f in codec.Decoder().feed(run.uart) if f.message.name == "telemetry"]
        if tel:
            return int(tel[0].values["challenge"])
    raise ToolchainError(f"the firmware in simavr sent no telemetry in its first {seconds:g} s")

