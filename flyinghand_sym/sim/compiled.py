"""CasADi Functions compiled to native code with the host C compiler, cached by content hash.

``compiled(f)`` generates C for ``f`` (CasADi's code generator, double), compiles it to a shared
library in the cache folder (``$FLYINGHAND_CACHE`` or ``~/.cache/flyinghand_sym``) named by the SHA-256 of
the generated source and the compiler flags, and returns ``casadi.external`` of it: the same inputs and
outputs as ``f``, evaluated in compiled code, no Python per operation. A second call with the same
function costs a hash and a load.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from ..cache import cache_dir
from ..params import FlyingHandError

CFLAGS = ["-O2", "-fPIC", "-shared", "-w"]


class CompileError(FlyingHandError):
    exit_code = 3


def compiled(f: ca.Function) -> ca.Function:
    """Native-code twin of ``f`` (cached by the hash of its generated C)."""
    name = f.name()
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        cg.add(f)
        cg.generate(tmp + os.sep)
        text = (Path(tmp) / f"{name}.c").read_text()
    cc = os.environ.get("CC", "gcc")
    digest = hashlib.sha256((text + cc + " ".join(CFLAGS)).encode()).hexdigest()[:20]
    so = cache_dir() / f"{name}_{digest}.so"
    if not so.exists():
        with tempfile.TemporaryDirectory(dir=cache_dir()) as tmp:
            c = Path(tmp) / f"{name}.c"
            c.write_text(text)
            out = Path(tmp) / so.name
            r = subprocess.run([cc, *CFLAGS, "-o", str(out), str(c), "-lm"], capture_output=True, text=True)
            if r.returncode != 0:
                raise CompileError(f"{cc} could not compile {name}: {(r.stderr or r.stdout).strip().splitlines()[:1]}")
            os.replace(out, so)
    return ca.external(name, str(so))
