"""The AVR side of codegen under one name, by job: the toolchain (``toolchain.py``: avr-gcc, the Arduino
core, sizes), simavr (``simavr.py``: the harness and firmware runs) and the bench (``bench.py``: every
function called on input vectors, cycle-counted). The processor-in-the-loop ``LockStep`` is
``pil.lockstep``'s. This module holds nothing of its own: it names the three rooms' public functions for
the callers that use them together (``generate``, the benchmarks, the tests).
"""

from __future__ import annotations

from .bench import (
    FLOAT_IO_C,
    LINK_BENCH_C,
    Bench,
    CallResult,
    bench_firmware_source,
    build_bench,
    build_link_bench,
    float32_inputs,
    function_flash,
    run_stream,
    run_vectors,
)
from .simavr import FirmwareRun, boot_challenge, build_harness, run_firmware, run_harness, run_sketch
from .toolchain import (
    ARDUINO_CORE,
    CFLAGS,
    MCU,
    SIMAVR_INCLUDE,
    WARN,
    LibraryBuild,
    ToolchainError,
    build_library,
    build_sketch,
    compile_object,
    firmware_size,
    link_firmware,
    missing_tools,
    object_size,
    require_tools,
    run_tool,
    symbol_sizes,
)

__all__ = ["ARDUINO_CORE", "CFLAGS", "FLOAT_IO_C", "LINK_BENCH_C", "MCU", "SIMAVR_INCLUDE", "WARN", "Bench",
           "CallResult", "FirmwareRun", "LibraryBuild", "ToolchainError", "bench_firmware_source", "build_bench",
           "build_harness", "build_library", "build_link_bench", "build_sketch", "compile_object", "firmware_size",
           "float32_inputs", "function_flash", "link_firmware", "missing_tools", "object_size", "require_tools",
           "boot_challenge", "run_firmware", "run_harness", "run_sketch", "run_stream", "run_tool", "run_vectors",
           "symbol_sizes"]
