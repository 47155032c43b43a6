"""The flight firmware as a board takes it: its Intel HEX (``avr-objcopy`` from the ELF that
``toolchain.build_sketch`` links), the command lines that flash it (``avrdude``, the Debian package, and
``arduino-cli``), and flashing with ``avrdude`` through the Mega 2560's bootloader.
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import time
from pathlib import Path

from .toolchain import MCU, ToolchainError, firmware_size, run_tool

# the Mega 2560's bootloader (stk500v2) speaks at this rate; avrdude's programmer id for it is "wiring"
BOOTLOADER_BAUD = 115200
PROGRAMMER = "wiring"
FQBN = "arduino:avr:mega:cpu=atmega2560"


def firmware_hex(elf: Path, out: Path) -> dict:
    """Write the firmware's flash image as Intel HEX (``avr-objcopy -O ihex``, the EEPROM's section left
    out) and say what it holds.

    Parameters
    ----------
    elf : Path
        The firmware (``toolchain.build_sketch``).
    out : Path
        The ``.hex`` to write (a temporary file: the caller moves it into place).

    Returns
    -------
    dict
        ``flash_bytes`` and ``sram_bytes`` (``toolchain.firmware_size``) and ``sha256`` of the ``.hex``.
    """
    run_tool(["avr-objcopy", "-O", "ihex", "-R", ".eeprom", str(elf), str(out)], "avr-objcopy (the .hex)")
    flash, sram = firmware_size(elf)
    return {"flash_bytes": flash, "sram_bytes": sram, "sha256": hashlib.sha256(out.read_bytes()).hexdigest()}


def flash_commands(hex_path: Path, port: str = "/dev/ttyACM0") -> dict:
    """The command lines that flash ``hex_path`` onto a Mega 2560 on ``port`` through its bootloader.

    Parameters
    ----------
    hex_path : Path
        The firmware's ``.hex``.
    port : str, default "/dev/ttyACM0"
        The board's serial port (the Mega's USB port on Linux).

    Returns
    -------
    dict
        ``avrdude`` and ``arduino-cli``: argv lists.
    """
    return {"avrdude": ["avrdude", "-p", MCU, "-c", PROGRAMMER, "-P", port, "-b", str(BOOTLOADER_BAUD), "-D",
                        "-U", f"flash:w:{hex_path}:i"],
            "arduino-cli": ["arduino-cli", "upload", "-p", port, "--fqbn", FQBN, "--input-file", str(hex_path)]}


def flash(hex_path: Path, port: str, timeout: float = 120.0) -> str:
    """Flash ``hex_path`` with ``avrdude`` (write, then its own verify of every byte).

    Parameters
    ----------
    hex_path : Path
        The firmware's ``.hex``.
    port : str
        The board's serial port.
    timeout : float, default 120.0
        s.

    Returns
    -------
    str
        avrdude's last line (its verification). Raises ToolchainError (exit 3) when avrdude is missing or
        fails, with its first error line.
    """
    if shutil.which("avrdude") is None:
        raise ToolchainError("avrdude missing: apt-get install -y avrdude")
    argv = flash_commands(hex_path, port)["avrdude"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines, end = [], time.monotonic() + timeout
    try:
        for line in proc.stdout:                 # avrdude reports on stderr, a line at a time
            line = line.strip()
            if line:
                lines.append(line)
            # avrdude 7 goes on after a port it cannot open (ioctl errors on no file, for ever): stop it there
            if "cannot open port" in line or time.monotonic() > end:
                proc.kill()
                break
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    if time.monotonic() > end:
        raise ToolchainError(f"avrdude on {port}: no answer in {timeout:g} s")
    if proc.returncode != 0:
        why = next((ln for ln in lines if "error" in ln.lower() or "can't" in ln.lower() or "cannot" in ln.lower()),
                   lines[-1] if lines else f"exit {proc.returncode}")
        raise ToolchainError(f"avrdude on {port} failed: {why}")
    return lines[-1] if lines else "done"
