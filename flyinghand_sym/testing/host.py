"""Build the host C library (double) with the system C compiler and call it through ctypes.

Used by the tests (generated C against the SymPy model) and the benchmarks (ns per call).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
from pathlib import Path

import numpy as np

from ..params import FlyingHandError
from ..symbolic import SymbolicFunction

HOST_CFLAGS = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2", "-fPIC"]


class HostBuildError(FlyingHandError):
    """The host C compiler failed on the generated library: exit 3."""
    exit_code = 3


def build_host_library(c_dir: Path, out_dir: Path) -> Path:
    """Compile ``c_dir/*.c`` into a shared library (warnings are errors); cached by content hash.

    Parameters
    ----------
    c_dir : Path
        The host C (``generated/c``).
    out_dir : Path
        Where the library goes.

    Returns
    -------
    Path
        The ``.so``.
    """
    c_dir, out_dir = Path(c_dir), Path(out_dir)
    srcs = sorted(c_dir.glob("*.c"))
    h = hashlib.sha256()
    for p in sorted(c_dir.glob("*.[ch]")):
        h.update(p.name.encode() + p.read_bytes())
    so = out_dir / f"libflyinghand_{h.hexdigest()[:16]}.so"
    if not so.exists():
        out_dir.mkdir(parents=True, exist_ok=True)
        cc = os.environ.get("CC", "gcc")
        r = subprocess.run([cc, *HOST_CFLAGS, "-shared", "-o", str(so), *map(str, srcs), "-lm"],
                           capture_output=True, text=True)
        if r.returncode != 0:
            raise HostBuildError(f"{cc} failed on {c_dir}: {(r.stderr or r.stdout).strip().splitlines()[0]}")
    return so


class HostLibrary:
    """ctypes face of the host library: ``lib.call(sf, **inputs) -> (status, outputs)``."""

    def __init__(self, so: Path):
        self.dll = ctypes.CDLL(str(so))

    def call(self, sf: SymbolicFunction, **inputs) -> tuple[int, dict[str, np.ndarray]]:
        fn = getattr(self.dll, sf.name)
        fn.restype = ctypes.c_int
        args, keep, outs = [], [], {}
        for p in sf.inputs:
            x = np.ascontiguousarray(np.asarray(inputs[p.name], dtype=np.float64).reshape(-1))
            if x.size != p.size:
                raise ValueError(f"{sf.name}: {p.name} needs {p.size} values")
            if p.size == 1:
                args.append(ctypes.c_double(float(x[0])))
            else:
                keep.append(x)
                args.append(x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        for p in sf.outputs:
            if p.name == "status":
                continue
            y = np.full(p.size, np.nan)
            outs[p.name] = y
            args.append(y.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        status = fn(*args)
        return int(status), outs
