"""The real AVR toolchain: avr-gcc builds, simavr runs, sizes, cycles and stack.

- ``build_library``: compiles the Arduino library's C for the ATmega2560 with
  ``-Os -std=c99 -Wall -Wextra -Werror`` (the Arduino IDE's "All" level; fails on any warning).
- ``run_vectors``: builds a bench firmware that calls every Arduino function on input vectors fed by
  the simavr harness (``templates/simavr_harness.c``, linked with libsimavr), and returns per call the
  float outputs, the status, the cycles between two GPIOR0 markers (minus the markers' own cost) and
  the peak stack of the call.
- ``build_sketch`` / ``run_sketch``: builds the example sketch against the real Arduino core
  (Debian ``arduino-core-avr``) and runs it in simavr with ADC inputs, capturing its Serial output.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ..fileio import write_tree
from ..params import FlyingHandError, Params
from ..symbolic import SymbolicFunction
from .arduino import arduino_files
from .catalogue import entries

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


def _run(cmd: list[str], what: str, **kw) -> subprocess.CompletedProcess:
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
    _run(["avr-gcc", *flags, "-c", str(src), "-o", str(obj)], f"avr-gcc {Path(src).name}")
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
    _run(["avr-gcc", "-mmcu=" + MCU, "-Os", "-Wl,--gc-sections", "-o", str(elf), *map(str, objects), "-lm"], what)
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
    r = _run(["avr-size", str(path)], "avr-size")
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
    r = _run(["avr-nm", "-S", "--size-sort", str(elf)], "avr-nm")
    out = {}
    for line in r.stdout.splitlines():
        parts = line.split()
        if len(parts) == 4:
            out[parts[3]] = int(parts[1], 16)
    return out


# ---------------------------------------------------------------- bench firmware and the harness

# firmware side of the harness protocol: a float read from GPIOR2, a float written to GPIOR1
FLOAT_IO_C = ("static float rdf(void) { union { float f; uint8_t b[4]; } u; uint8_t i;\n"
              "  for (i = 0; i < 4; ++i) u.b[i] = GPIOR2; return u.f; }\n"
              "static void wrf(float x) { union { float f; uint8_t b[4]; } u; uint8_t i; u.f = x;\n"
              "  for (i = 0; i < 4; ++i) GPIOR1 = u.b[i]; }")


def bench_firmware_source(fns: list[SymbolicFunction]) -> str:
    """The C of the bench firmware: it reads a function number and its inputs from GPIOR2, calls the function
    between the GPIOR0 markers and writes its status and outputs to GPIOR1, until 0xFF.

    Parameters
    ----------
    fns : list of SymbolicFunction
        The Arduino library's functions, numbered from 1.

    Returns
    -------
    str
        C source.
    """
    lines = ["/* flyinghand_sym bench firmware: inputs from GPIOR2, markers on GPIOR0, results to GPIOR1. */",
             "#include <avr/io.h>", "#include <avr/interrupt.h>", "#include <avr/sleep.h>", "#include <stdint.h>",
             '#include "FlyingHand.h"', "",
             FLOAT_IO_C,
             "static void rdv(float *x, uint8_t n) { uint8_t i; for (i = 0; i < n; ++i) x[i] = rdf(); }",
             "static void wrv(const float *x, uint8_t n) { uint8_t i; for (i = 0; i < n; ++i) wrf(x[i]); }", "",
             "int main(void) {", "  for (;;) {", "    uint8_t id = GPIOR2;", "    int st = 0;",
             "    if (id == 0xFF) break;", "    switch (id) {",
             "    case 0: GPIOR0 = 1; GPIOR0 = 2; break;"]
    for i, sf in enumerate(fns, start=1):
        decl, call_args, reads, writes = [], [], [], []
        for p in sf.inputs:
            decl.append(f"float in_{p.name}[{p.size}];")
            reads.append(f"rdv(in_{p.name}, {p.size});")
            call_args.append(f"in_{p.name}[0]" if p.size == 1 else f"in_{p.name}")
        for p in sf.outputs:
            if p.name == "status":
                continue
            decl.append(f"float out_{p.name}[{p.size}];")
            writes.append(f"wrv(out_{p.name}, {p.size});")
            call_args.append(f"out_{p.name}")
        lines.append(f"    case {i}: {{ {' '.join(decl)}")
        lines.append(f"      {' '.join(reads)}")
        lines.append(f"      GPIOR0 = 1; st = {sf.name}({', '.join(call_args)}); GPIOR0 = 2;")
        lines.append(f"      GPIOR1 = (uint8_t)st; {' '.join(writes)} }} break;")
    lines += ["    default: break;", "    }", "  }", "  cli();", "  sleep_enable();", "  sleep_cpu();",
              "  return 0;", "}", ""]
    return "\n".join(lines)


LINK_BENCH_C = """/* flyinghand_sym link bench firmware: frames from GPIOR2, markers on GPIOR0, results to GPIOR1. */
#include <avr/io.h>
#include <avr/interrupt.h>
#include <avr/sleep.h>
#include <stdint.h>
#include "fh_link.h"

static fh_link_rx rx;
static uint8_t buf[FH_LINK_MAX_FRAME + 8];
static uint8_t out[FH_LINK_MAX_FRAME];

int main(void) {
  fh_link_rx_init(&rx);
  for (;;) {
    uint8_t cmd = GPIOR2;   /* 1: a frame follows (length, bytes incl. its 0x00); 0xFF: stop */
    if (cmd != 1) break;
    uint8_t n = GPIOR2;
    for (uint8_t i = 0; i < n; ++i) buf[i] = GPIOR2;
    int r = 0;
    GPIOR0 = 1;
    for (uint8_t i = 0; i < n; ++i) { int k = fh_link_push(&rx, buf[i]); if (k) r = k; }
    GPIOR0 = 2;
    GPIOR1 = (uint8_t)r;
    if (r == 1) {
      size_t m = fh_link_encode(rx.hdr.id, rx.hdr.seq, rx.hdr.t_us, &rx.msg, out);
      for (size_t i = 0; i < m; ++i) GPIOR1 = out[i];
    } else {
      for (uint8_t i = 0; i < FH_LINK_REASONS; ++i) GPIOR1 = (uint8_t)rx.rejected[i];
    }
  }
  cli();
  sleep_enable();
  sleep_cpu();
  return 0;
}
"""


def build_link_bench(lib_src: Path, out: Path) -> Path:
    """The link's bench firmware for the ATmega2560: the generated ``fh_link.c`` of the Arduino library
    (``lib_src``, its src/ folder) and a main that pushes each frame it reads from GPIOR2 through
    ``fh_link_push`` between the GPIOR0 markers, then writes the result and the re-encoded frame (or the
    reject counts) to GPIOR1 (``run_harness`` reads them).

    Parameters
    ----------
    lib_src : Path
        The library's src/ (fh_link.h, fh_link.c).
    out : Path
        The build folder.

    Returns
    -------
    Path
        The ELF. Raises ToolchainError (exit 3).
    """
    require_tools()
    out.mkdir(parents=True, exist_ok=True)
    (out / "link_bench.c").write_text(LINK_BENCH_C)
    objs = [compile_object(Path(lib_src) / "fh_link.c", out / "fh_link.o"),
            compile_object(out / "link_bench.c", out / "link_bench.o", include=(Path(lib_src),))]
    return link_firmware(out / "link_bench.elf", objs, "linking the link bench")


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
        _run([os.environ.get("CC", "gcc"), "-O2", "-w", f"-I{SIMAVR_INCLUDE.parent}", "-o", str(exe), str(c),
              "-lsimavr"], "building the simavr harness")
    return exe


@dataclass
class Bench:
    """The bench firmware: the ELF, the simavr harness, the functions by number, the library build and the
    harness's own cycles per call.
    """
    elf: Path
    harness: Path
    fns: list[SymbolicFunction]
    library: LibraryBuild
    overhead_cycles: int = 0


def build_bench(params: Params, out: Path, approx_trig: bool = True, fast_float: bool | None = None,
                transform: Callable[[dict], dict] | None = None) -> Bench:
    """Write the Arduino library under ``out``, compile it (-Werror) and link the bench firmware
    (baselines: ``approx_trig=False``, the same library with libm sin/cos and avr-libc float ops;
    ``fast_float=False``, polynomial sin/cos with avr-libc's float add and multiply; ``transform``
    rewrites the library's files {path: text} first, for the benchmarks' probes of other arithmetic).

    Parameters
    ----------
    params : Params
        The parameter set.
    out : Path
        The build folder.
    approx_trig : bool, default True
        Polynomial sin/cos of the joint angles.
    fast_float : bool, optional
        The assembly float routines (default: as ``approx_trig``).
    transform : callable, optional
        {path: text} -> {path: text}, applied to the library's files first.

    Returns
    -------
    Bench
        The firmware, the harness, the functions, the library build and the harness's own cycles per call.
    """
    require_tools()
    lib_root = out / "FlyingHand"
    files = arduino_files(params, approx_trig, fast_float)
    write_tree(lib_root, transform(files) if transform is not None else files)
    lib = build_library(lib_root, out / "obj")
    fns = [e.function(params) for e in entries("arduino")]
    fw_c = out / "bench.c"
    fw_c.write_text(bench_firmware_source(fns))
    fw_o = compile_object(fw_c, out / "obj" / "bench.o", include=(lib_root / "src",))
    elf = link_firmware(out / "bench.elf", [fw_o, *lib.objects], "linking the bench firmware")
    bench = Bench(elf, build_harness(out), fns, lib)
    calib = _harness(bench, bytes([0, 0xFF]))
    bench.overhead_cycles = calib[0][0]
    return bench


def _harness(bench: Bench, stream: bytes) -> list[tuple[int, int, bytes]]:
    return run_harness(bench.harness, bench.elf, stream)


@dataclass
class CallResult:
    """One call in simavr: outputs by port, status, cycles and peak stack (bytes)."""
    outputs: dict[str, np.ndarray]
    status: int
    cycles: int
    stack_bytes: int


def run_vectors(bench: Bench, name: str, vectors: list[dict[str, np.ndarray]]) -> list[CallResult]:
    """Run Arduino function ``name`` in simavr on each input dict (float32-rounded).

    Parameters
    ----------
    bench : Bench
        The bench (``build_bench``).
    name : str
        The function (``fh_...``).
    vectors : list of dict
        Inputs by port name, in the ports' units.

    Returns
    -------
    list of CallResult
        Outputs, status, cycles (the harness's own subtracted) and peak stack bytes per call.
    """
    idx = next(i for i, sf in enumerate(bench.fns, start=1) if sf.name == name)
    sf = bench.fns[idx - 1]
    stream = bytearray()
    for v in vectors:
        stream.append(idx)
        for p in sf.inputs:
            x = np.asarray(v[p.name], dtype=np.float32).reshape(-1)
            if x.size != p.size:
                raise ValueError(f"{name}: input {p.name} needs {p.size} values, got {x.size}")
            stream += x.astype("<f4").tobytes()
    stream.append(0xFF)
    results = []
    for cycles, stack, raw in _harness(bench, bytes(stream)):
        status = raw[0]
        vals = np.frombuffer(raw[1:], dtype="<f4").astype(float)
        outs, k = {}, 0
        for p in sf.outputs:
            if p.name == "status":
                continue
            outs[p.name] = vals[k:k + p.size]
            k += p.size
        results.append(CallResult(outs, status, cycles - bench.overhead_cycles, stack))
    if len(results) != len(vectors):
        raise ToolchainError(f"simavr returned {len(results)} results for {len(vectors)} calls of {name}")
    return results


def function_flash(bench: Bench) -> dict[str, int]:
    """Flash bytes per exported function: public wrapper + kernel entry + CasADi kernel body.

    Parameters
    ----------
    bench : Bench
        The bench.

    Returns
    -------
    dict of str to int
        Function -> flash bytes.
    """
    sizes = symbol_sizes(bench.elf)
    out = {}
    for i, sf in enumerate(bench.fns):
        k = "fhk_" + sf.name[3:]
        out[sf.name] = sizes.get(sf.name, 0) + sizes.get(k, 0) + sizes.get(f"casadi_f{i}", 0)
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


# ---------------------------------------------------------------- the example sketch on the real core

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
            _run([*lang, *CFLAGS, *defs, *inc, "-w", "-c", str(src), "-o", str(o)], f"Arduino core {src.name}")
        objs.append(o)
    return objs


def _core_archive(out: Path) -> Path:
    """The Arduino core as the IDE links it, an archive (``core.a``): only the objects the sketch needs come
    in (a sketch with its own UART interrupts and no ``Serial`` does not get HardwareSerial's)."""
    objs = _core_objects(out)
    archive = out / "core.a"
    if not archive.exists():
        _run(["avr-gcc-ar", "rcs", str(archive), *map(str, objs)], "the Arduino core's archive")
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
    _run(["avr-g++", "-std=gnu++11", "-fno-exceptions", "-fno-threadsafe-statics", *CFLAGS, *defs, *inc,
          "-Wall", "-Wextra", "-Werror", "-c", str(cpp), "-o", str(o)], f"avr-g++ {ino.name}")
    elf = out / f"{sketch}.elf"
    _run(["avr-gcc", "-mmcu=" + MCU, "-Os", "-Wl,--gc-sections", "-o", str(elf), str(o),
          *map(str, lib.objects), str(_core_archive(out / "core")), "-lm"], f"linking {sketch}")
    return elf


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
    """

    def __init__(self, elf: Path, harness: Path, pwm_pins=(), digital_pins=(), vcc: float = 5.0):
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


def float32_inputs(sf: SymbolicFunction, vec: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Round inputs to float32 (what the AVR sees), back as float64 for the double reference.

    Parameters
    ----------
    sf : SymbolicFunction
        The function.
    vec : dict
        Inputs by port name.

    Returns
    -------
    dict of str to numpy.ndarray
        The same inputs, rounded through float32.
    """
    return {p.name: np.asarray(vec[p.name], dtype=np.float32).astype(float).reshape(-1) for p in sf.inputs}



