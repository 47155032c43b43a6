"""CasADi Functions compiled to native code with the host C compiler, cached by content hash.

``compiled(f)`` generates C for ``f`` (CasADi's code generator, double), compiles it to a shared
library in the cache folder (``$FLYINGHAND_CACHE`` or ``~/.cache/flyinghand_sym``) named by the SHA-256 of
the generated source and the compiler flags, and returns ``casadi.external`` of it: the same inputs and
outputs as ``f``, evaluated in compiled code, no Python per operation. A second call with the same
function costs a hash and a load. ``native(f)`` loads the same library through ctypes for the inner loop
of the simulation: inputs and outputs in preallocated NumPy buffers, a few microseconds per call less than
a CasADi call with its conversions.
"""

from __future__ import annotations

import atexit
import ctypes
import hashlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from ..cache import cache_dir
from ..fileio import write_atomic
from ..params import FlyingHandError

CFLAGS = ["-O2", "-fPIC", "-shared", "-w"]


class CompileError(FlyingHandError):
    """The host C compiler failed on a generated function: exit 3."""
    exit_code = 3


_SCRATCH: list = []


def _library_folder() -> Path:
    """The cache folder, or (when it cannot be used) a folder of this process's own, removed at exit."""
    d = cache_dir()
    if d is not None:
        return d
    if not _SCRATCH:
        t = tempfile.TemporaryDirectory(prefix="fh_native_")
        atexit.register(t.cleanup)
        _SCRATCH.append(t)
    return Path(_SCRATCH[0].name)


def _digest_file(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def shared_library(f: ca.Function) -> Path:
    """The compiled shared library of ``f`` (built once, cached by the hash of its generated C).

    A cached library is loaded only if its bytes match the SHA-256 recorded beside it when it was built
    (a truncated or edited ``.so`` is rebuilt with one warning, never loaded).

    Parameters
    ----------
    f : casadi.Function
        The function.

    Returns
    -------
    Path
        The ``.so``.
    """
    name = f.name()
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        cg.add(f)
        cg.generate(tmp + os.sep)
        text = (Path(tmp) / f"{name}.c").read_text()
    cc = os.environ.get("CC", "gcc")
    digest = hashlib.sha256((text + cc + " ".join(CFLAGS)).encode()).hexdigest()[:20]
    folder = _library_folder()
    so = folder / f"{name}_{digest}.so"
    check = so.with_name(so.name + ".sha256")
    if so.exists():
        try:
            ok = check.read_text().strip() == _digest_file(so)
        except OSError:
            ok = False
        if ok:
            return so
        print(f"[flyinghand] warning: cached library {so} does not match its recorded digest: rebuilding",
              file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        c = Path(tmp) / f"{name}.c"
        c.write_text(text)
        out = Path(tmp) / so.name
        r = subprocess.run([cc, *CFLAGS, "-o", str(out), str(c), "-lm"], capture_output=True, text=True)
        if r.returncode != 0:
            raise CompileError(f"{cc} could not compile {name}: {(r.stderr or r.stdout).strip().splitlines()[:1]}")
        write_atomic(check, _digest_file(out) + "\n")
        os.replace(out, so)
    return so


def compiled(f: ca.Function) -> ca.Function:
    """Native-code twin of ``f`` (cached by the hash of its generated C).

    Parameters
    ----------
    f : casadi.Function
        The function.

    Returns
    -------
    casadi.Function
        ``casadi.external`` of the library.
    """
    return ca.external(f.name(), str(shared_library(f)))


class Native:
    """``f`` compiled and called through ctypes. Every input and output must be dense; ``__call__``
    copies the inputs into its buffers and returns its output buffers (overwritten by the next call)."""

    def __init__(self, f: ca.Function):
        for i in range(f.n_in()):
            if not f.sparsity_in(i).is_dense():
                raise CompileError(f"{f.name()}: input {f.name_in(i)} is sparse; Native needs dense inputs")
        for i in range(f.n_out()):
            if not f.sparsity_out(i).is_dense():
                raise CompileError(f"{f.name()}: output {f.name_out(i)} is sparse; Native needs dense outputs")
        self.name = f.name()
        self._lib = ctypes.CDLL(str(shared_library(f)))
        fn = getattr(self._lib, self.name)
        work = getattr(self._lib, f"{self.name}_work")
        sz = [ctypes.c_longlong() for _ in range(4)]
        work(*[ctypes.byref(v) for v in sz])
        n_arg, n_res, n_iw, n_w = (v.value for v in sz)
        self.inputs = [np.zeros(f.sparsity_in(i).shape, order="F") for i in range(f.n_in())]
        self.outputs = [np.zeros(f.sparsity_out(i).shape, order="F") for i in range(f.n_out())]
        dp = ctypes.POINTER(ctypes.c_double)
        self._arg = (dp * max(n_arg, 1))(*[a.ctypes.data_as(dp) for a in self.inputs])
        self._res = (dp * max(n_res, 1))(*[r.ctypes.data_as(dp) for r in self.outputs])
        self._iw = (ctypes.c_longlong * max(n_iw, 1))()
        self._w = (ctypes.c_double * max(n_w, 1))()
        fn.restype = ctypes.c_int
        self._fn = fn
        self._call = lambda: fn(self._arg, self._res, self._iw, self._w, 0)

    def __call__(self, *args):
        for buf, a in zip(self.inputs, args):
            buf[...] = np.reshape(a, buf.shape, order="F")
        if self._call() != 0:
            raise CompileError(f"{self.name} returned an error")
        return self.outputs


def native(f: ca.Function) -> Native:
    """``f`` compiled and called through ctypes (the fast path of the frame function).

    Parameters
    ----------
    f : casadi.Function
        Dense inputs and outputs.

    Returns
    -------
    Native
        Callable on NumPy arrays.
    """
    return Native(f)
