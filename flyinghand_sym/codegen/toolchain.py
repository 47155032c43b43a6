"""The real AVR toolchain: avr-gcc and avr-size, the Arduino core, and what they build.

- ``require_tools``: the toolchain, the Arduino core and simavr are there, or one line naming the packages;
- ``build_library``: compiles the Arduino library's C for the ATmega2560 with
  ``-Os -std=c99 -Wall -Wextra -Werror`` (the Arduino IDE's "All" level; fails on any warning);
- ``build_sketch``: builds a sketch of the library against the real Arduino core (Debian
  ``arduino-core-avr``);
- sizes: ``object_size``, ``firmware_size``, ``symbol_sizes``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from ..params import FlyingHandError

MCU = "atmega2560"
CFLAGS = ["-mmcu=" + MCU, "-DF_CPU=16000000UL", "-Os", "-ffunction-sections", "-fdata-sections"]
WARN = ["-Wall", "-Wextra", "-Werror"]  # the Arduino IDE's "All" warning level, as errors

# the Arduino AVR core and simavr's headers: Debian's places, or where FLYINGHAND_ARDUINO_CORE and
# FLYINGHAND_SIMAVR_INCLUDE say (another system, an arduino-cli install)
ARDUINO_CORE = Path(os.environ.get("FLYINGHAND_ARDUINO_CORE", "/usr/share/arduino/hardware/arduino/avr"))
SIMAVR_INCLUDE = Path(os.environ.get("FLYINGHAND_SIMAVR_INCLUDE", "/usr/include/simavr"))


class ToolchainError(FlyingHandError):
    """The AVR toolchain, the Arduino core or simavr is missing or failed: exit 3."""
    exit_code = 3


def missing_tools(sketch: bool = False) -> list[str]:
    """Debian packages that are missing for the AVR work (empty when everything is there).

    Parameters
    ----------
    sketch : bool, default False
        Also the Arduino AVR core (the example sketches).

    Returns
    -------
    list of str
        Debian package names.
    """
    need = []
    if not shutil.which("avr-gcc"):
        need.append("gcc-avr")
    if not shutil.which("avr-size") or not shutil.which("avr-nm"):
        need.append("binutils-avr")
    if not Path("/usr/lib/avr/include/avr/io.h").exists():
        need.append("avr-libc")
    if not (SIMAVR_INCLUDE / "sim_avr.h").exists():
        need.append("libsimavr-dev")
    if not shutil.which("simavr"):
        need.append("simavr")
    if sketch and not (ARDUINO_CORE / "cores/arduino/Arduino.h").exists():
        need.append("arduino-core-avr")
    return need


def require_tools(sketch: bool = False) -> None:
    """Raise ToolchainError (exit 3) naming the Debian packages to install when a tool is missing.

    Parameters
    ----------
    sketch : bool, default False
        Also require the Arduino AVR core.
    """
    need = missing_tools(sketch)
    if need:
        raise ToolchainError(f"AVR toolchain incomplete: apt-get install -y {' '.join(need)}")


def run_tool(cmd: list[str], what: str, **kw) -> subprocess.CompletedProcess:
    """Run one tool of the toolchain; its first error line, named by ``what``, if it fails.

    Parameters
    ----------
    cmd : list of str
        The command line.
    what : str
        What it does, for the error ("compiling fh_api.c").
    **kw
        More ``subprocess.run`` arguments.

    Returns
    -------
    subprocess.CompletedProcess
        The finished run (text output). Raises ToolchainError.
    """
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if r.returncode != 0:
        msg = (r.stderr or r.stdout).strip().splitlines()
        first = next((ln for ln in msg if "error" in ln or "warning" in ln), msg[0] if msg else "")
        raise ToolchainError(f"{what} failed: {first}")
    return r


def compile_object(src: Path, obj: Path, include: tuple = (), warnings_are_errors: bool = True,
                   stack_usage: bool = False) -> Path:
    """Compile one C or assembly file for the ATmega2560 with the library's flags.

    Parameters
    ----------
    src, obj : Path
        The source and the object to write.
    include : tuple of Path
        Include folders.
    warnings_are_errors : bool, default True
        ``-Wall -Wextra -Werror`` (the library's own code); False compiles with ``-w`` (foreign code,
        such as the benchmarks' peers).
    stack_usage : bool, default False
        Write ``-fstack-usage`` frames next to the object.

    Returns
    -------
    Path
        ``obj``. Raises ToolchainError (exit 3) with the compiler's first error line.
    """
    flags = [*CFLAGS, "-std=c99", *(WARN if warnings_are_errors else ["-w"]), *(f"-I{d}" for d in include)]
    if stack_usage:
        flags.append("-fstack-usage")
    run_tool(["avr-gcc", *flags, "-c", str(src), "-o", str(obj)], f"avr-gcc {Path(src).name}")
    return Path(obj)


def link_firmware(elf: Path, objects: list, what: str = "linking the firmware") -> Path:
    """Link objects (with avr-libc's libm) into an ELF for the ATmega2560, unused sections dropped.

    Parameters
    ----------
    elf : Path
        The firmware to write.
    objects : list of Path
        The objects.
    what : str
        Named in the error line.

    Returns
    -------
    Path
        ``elf``. Raises ToolchainError (exit 3).
    """
    run_tool(["avr-gcc", "-mmcu=" + MCU, "-Os", "-Wl,--gc-sections", "-o", str(elf), *map(str, objects), "-lm"], what)
    return Path(elf)


def object_size(path: Path) -> tuple[int, int]:
    """(flash, static SRAM) bytes of an object or firmware: text + data and data + bss (avr-size).

    Parameters
    ----------
    path : Path
        An object or ELF.

    Returns
    -------
    (int, int)
        Flash and static SRAM (bytes).
    """
    t, d, b = _size(path)
    return t + d, d + b


@dataclass


class LibraryBuild:
    """The compiled Arduino library: objects, flash and SRAM (bytes), each function's stack frame (bytes)."""
    objects: list[Path]
    flash_bytes: int  # text + data of the library objects
    sram_bytes: int  # data + bss of the library objects
    stack_frames: dict[str, int] = field(default_factory=dict)  # -fstack-usage per function


def build_library(lib_root: Path, out: Path) -> LibraryBuild:
    """Compile ``lib_root/src/*.c`` and ``*.S`` for the ATmega2560, warnings are errors.

    Parameters
    ----------
    lib_root : Path
        The Arduino library (``src/`` inside).
    out : Path
        The folder for the objects and their ``-fstack-usage`` frames.

    Returns
    -------
    LibraryBuild
        The objects, flash and SRAM bytes of the library, and each function's stack frame (bytes).
    """
    require_tools()
    out.mkdir(parents=True, exist_ok=True)
    objs = []
    for c in sorted([*(lib_root / "src").glob("*.c"), *(lib_root / "src").glob("*.S")]):
        objs.append(compile_object(c, out / (c.stem + ".o"), stack_usage=True))
    text = data = bss = 0
    for o in objs:
        t, d, b = _size(o)
        text, data, bss = text + t, data + d, bss + b
    frames = {}
    for su in out.glob("*.su"):
        for line in su.read_text().splitlines():
            m = re.match(r".*:\d+:\d+:(\w+)\s+(\d+)\s+", line)
            if m:
                frames[m.group(1)] = int(m.group(2))
    return LibraryBuild(objs, text + data, data + bss, frames)


def _size(path: Path) -> tuple[int, int, int]:
    r = run_tool(["avr-size", str(path)], "avr-size")
    t, d, b = r.stdout.strip().splitlines()[-1].split()[:3]
    return int(t), int(d), int(b)


def symbol_sizes(elf: Path) -> dict[str, int]:
    """The size of every symbol of a firmware (``avr-nm -S``).

    Parameters
    ----------
    elf : Path
        The firmware.

    Returns
    -------
    dict of str to int
        Symbol -> bytes.
    """
    r = run_tool(["avr-nm", "-S", "--size-sort", str(elf)], "avr-nm")
    out = {}
    for line in r.stdout.splitlines():
        parts = line.split()
        if len(parts) == 4:
            out[parts[3]] = int(parts[1], 16)
    return out


def firmware_size(elf: Path) -> tuple[int, int]:
    """(flash, static SRAM) bytes of a firmware (``object_size``).

    Parameters
    ----------
    elf : Path
        The firmware.

    Returns
    -------
    (int, int)
        Flash and static SRAM (bytes).
    """
    return object_size(elf)


def _core_objects(out: Path) -> list[Path]:
    core = ARDUINO_CORE / "cores/arduino"
    inc = [f"-I{core}", f"-I{ARDUINO_CORE / 'variants/mega'}"]
    defs = ["-DARDUINO=10807", "-DARDUINO_AVR_MEGA2560", "-DARDUINO_ARCH_AVR", "-DDECIMAL_DIG=9"]
    out.mkdir(parents=True, exist_ok=True)
    objs = []
    for src in sorted(core.iterdir()):
        if src.suffix not in (".c", ".cpp", ".S"):
            continue
        o = out / (src.name + ".o")
        if not o.exists():
            lang = {".c": ["avr-gcc", "-std=gnu11"], ".cpp": ["avr-g++", "-std=gnu++11", "-fno-exceptions",
                                                                 "-fno-threadsafe-statics", "-fpermissive"],
                    ".S": ["avr-gcc", "-x", "assembler-with-cpp"]}[src.suffix]
            run_tool([*lang, *CFLAGS, *defs, *inc, "-w", "-c", str(src), "-o", str(o)], f"Arduino core {src.name}")
        objs.append(o)
    return objs


def _core_archive(out: Path) -> Path:
    """The Arduino core as the IDE links it, an archive (``core.a``): only the objects the sketch needs come
    in (a sketch with its own UART interrupts and no ``Serial`` does not get HardwareSerial's)."""
    objs = _core_objects(out)
    archive = out / "core.a"
    if not archive.exists():
        run_tool(["avr-gcc-ar", "rcs", str(archive), *map(str, objs)], "the Arduino core's archive")
    return archive


def build_sketch(lib_root: Path, out: Path, sketch: str = "ManipulatorImpedance") -> Path:
    """Build ``examples/<sketch>/<sketch>.ino`` against the Arduino core; our code with -Werror.

    Parameters
    ----------
    lib_root : Path
        The Arduino library with its ``examples/``.
    out : Path
        The build folder.
    sketch : str, default "ManipulatorImpedance"
        The example's name.

    Returns
    -------
    Path
        The firmware (ELF).
    """
    require_tools(sketch=True)
    core = ARDUINO_CORE / "cores/arduino"
    # -I, not -isystem: avr-gcc wraps system headers in an implicit extern "C", which breaks Arduino.h
    inc = [f"-I{core}", f"-I{ARDUINO_CORE / 'variants/mega'}", f"-I{lib_root / 'src'}"]
    defs = ["-DARDUINO=10807", "-DARDUINO_AVR_MEGA2560", "-DARDUINO_ARCH_AVR", "-DDECIMAL_DIG=9"]
    lib = build_library(lib_root, out / "lib")
    ino = lib_root / "examples" / sketch / f"{sketch}.ino"
    cpp = out / f"{sketch}.ino.cpp"
    cpp.write_text(f'#line 1 "{ino.name}"\n' + ino.read_text())
    o = out / f"{sketch}.o"
    run_tool(["avr-g++", "-std=gnu++11", "-fno-exceptions", "-fno-threadsafe-statics", *CFLAGS, *defs, *inc,
          "-Wall", "-Wextra", "-Werror", "-c", str(cpp), "-o", str(o)], f"avr-g++ {ino.name}")
    elf = out / f"{sketch}.elf"
    run_tool(["avr-gcc", "-mmcu=" + MCU, "-Os", "-Wl,--gc-sections", "-o", str(elf), str(o),
          *map(str, lib.objects), str(_core_archive(out / "core")), "-lm"], f"linking {sketch}")
    return elf
