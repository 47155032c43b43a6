"""The AVR bench: every Arduino function of the library called on input vectors in simavr.

``build_bench`` builds the library for a ``Target`` and a bench firmware (generated here) that calls each
function on the vectors the harness feeds it; ``run_vectors`` returns per call the float outputs, the
status, the cycles between two GPIOR0 markers (minus the markers' own cost) and the peak stack of the
call. ``build_link_bench`` does the same for the link's receiver (``fh_link.c``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..fileio import write_tree
from ..params import Params
from ..symbolic import SymbolicFunction
from ..templating import template_source
from .arduino import arduino_files
from .catalogue import entries
from .render import render
from .simavr import build_harness, run_harness
from .target import ARDUINO, Target
from .toolchain import (
    LibraryBuild,
    ToolchainError,
    build_library,
    compile_object,
    link_firmware,
    require_tools,
    symbol_sizes,
)

FLOAT_IO_C = template_source("codegen", "bench/float_io.c")  # rdf / wrf: a float through GPIOR2 / GPIOR1
LINK_BENCH_C = template_source("codegen", "bench/link_bench.c")  # the link's bench firmware


@dataclass(frozen=True)


class BenchFunction:
    """One function as the bench firmware calls it."""

    name: str  # fh_...
    inputs: tuple  # its inputs (``Port``)
    results: tuple  # its outputs but the status
    call_args: tuple  # the call's arguments (C)


@dataclass(frozen=True)


class BenchContext:
    """What ``templates/bench/bench.c.j2`` reads."""

    functions: tuple  # every BenchFunction, numbered from 1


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
    funcs = []
    for sf in fns:
        results = tuple(p for p in sf.outputs if p.name != "status")
        args = tuple(f"in_{p.name}[0]" if p.size == 1 else f"in_{p.name}" for p in sf.inputs)
        funcs.append(BenchFunction(sf.name, tuple(sf.inputs), results, args + tuple(f"out_{p.name}" for p in results)))
    return render("bench/bench.c.j2", BenchContext(tuple(funcs)))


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


def build_bench(params: Params, out: Path, target: Target = ARDUINO,
                transform: Callable[[dict], dict] | None = None) -> Bench:
    """Write the Arduino library under ``out``, compile it (-Werror) and link the bench firmware
    (baselines: ``ARDUINO_LIBM``, the same library with libm sin/cos and avr-libc float ops;
    ``ARDUINO_LIBFLOAT``, polynomial sin/cos with avr-libc's float add and multiply; ``transform``
    rewrites the library's files {path: text} first, for the benchmarks' probes of other arithmetic).

    Parameters
    ----------
    params : Params
        The parameter set.
    out : Path
        The build folder.
    target : Target, default ARDUINO
        The library's build (``codegen.target``).
    transform : callable, optional
        {path: text} -> {path: text}, applied to the library's files first.

    Returns
    -------
    Bench
        The firmware, the harness, the functions, the library build and the harness's own cycles per call.
    """
    require_tools()
    lib_root = out / "FlyingHand"
    files = arduino_files(params, target)
    write_tree(lib_root, transform(files) if transform is not None else files)
    lib = build_library(lib_root, out / "obj")
    fns = [e.function(params) for e in entries("arduino")]
    fw_c = out / "bench.c"
    fw_c.write_text(bench_firmware_source(fns))
    fw_o = compile_object(fw_c, out / "obj" / "bench.o", include=(lib_root / "src",))
    elf = link_firmware(out / "bench.elf", [fw_o, *lib.objects], "linking the bench firmware")
    bench = Bench(elf, build_harness(out), fns, lib)
    calib = run_stream(bench, bytes([0, 0xFF]))
    bench.overhead_cycles = calib[0][0]
    return bench


def run_stream(bench: Bench, stream: bytes) -> list[tuple[int, int, bytes]]:
    """The bench firmware run in simavr on one input stream.

    Parameters
    ----------
    bench : Bench
        The bench.
    stream : bytes
        What the firmware reads from GPIOR2.

    Returns
    -------
    list of (int, int, bytes)
        Per call: cycles, peak stack (bytes) and the bytes written (``simavr.run_harness``).
    """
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
    for cycles, stack, raw in run_stream(bench, bytes(stream)):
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
