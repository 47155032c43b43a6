"""The Arduino kernels' straight-line C, run statement by statement in Python.

The kernels are CasADi C after the passes of :mod:`flyinghand_sym.codegen.c_export`: ``aN=...;`` assignments of calls
(``fh_fmul``, ``fh_fma``, ...), selects on ``fh_nz``, ``fh_scI=fh_sincos(aN);`` and ``res[i][j]=aN;``.
:func:`interpret` evaluates them with the float operations given as Python functions: in double
(every operation exact) it checks that a pass keeps a kernel's results (tests/test_codegen.py); with
``on_assign`` it records the value every statement assigns (the ranges behind a fixed-point format).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from types import SimpleNamespace

import numpy as np

EXACT_OPS = {"fh_fmul": lambda x, y: x * y, "fh_fadd": lambda x, y: x + y, "fh_fma": lambda x, y, z: x * y + z,
             "casadi_sq": lambda x: x * x, "casadi_fabs": abs, "casadi_fmax": max, "casadi_fmin": min,
             "fh_finv": lambda x: 1.0 / x, "fh_twice": lambda x: 2.0 * x, "fh_flt": lambda x, y: float(x < y),
             "fh_fle": lambda x, y: float(x <= y), "fh_fsqrt": np.sqrt}
"""The float operations of the Arduino kernels, in double (every one exact)."""

_RES = re.compile(r"(?:if \(res\[\d+\]!=0\) )?res\[(\d+)\]\[(\d+)\]=(a\d+);$")
_SINCOS = re.compile(r"(fh_sc\d+)=fh_sincos\((a\d+)\);$")
_ASSIGN = re.compile(r"(a\d+)=(.*);$")


def _python(expr: str) -> str:
    """One right-hand side of the kernel C as a Python expression."""
    e = re.sub(r"arg\[(\d+)\]\? arg\[\d+\]\[(\d+)\] : 0", r"arg[\1][\2]", expr)
    e = re.sub(r"\((a\d+)\?(a\d+):0\)", r"(\2 if \1 else 0.0)", e)
    e = re.sub(r"\(fh_nz\((a\d+)\)\?(a\d+):0\)", r"(\2 if \1 != 0 else 0.0)", e)
    e = re.sub(r"\(fh_nz\((a\d+)\)\?(a\d+):(a\d+)\)", r"(\2 if \1 != 0 else \3)", e)
    e = re.sub(r"\(fh_nz\((a\d+)\)\?\(casadi_real\)0:\(casadi_real\)1\)", r"(0.0 if \1 != 0 else 1.0)", e)
    e = re.sub(r"fh_nz\((a\d+)\)", r"(\1 != 0)", e)
    return re.sub(r"\(!(a\d+)\)", r"(not \1)", e).replace("||", " or ").replace("&&", " and ")


def interpret(kernel: str, args: list, ops: dict,
              on_assign: Callable[[int, str, float], None] | None = None) -> dict:
    """Run one kernel body with the float operations ``ops`` (``fh_sin``/``fh_cos`` stand for what
    fh_sincos returns); returns {(i, j): value} of its ``res`` stores. ``on_assign(line, name, value)``
    is called after every ``aN=...;`` (line: its index in ``kernel.splitlines()``).

    Parameters
    ----------
    kernel : str
        One kernel's C body.
    args : list
        The inputs, per ``arg`` index a sequence of floats.
    ops : dict
        C function name -> Python callable.
    on_assign : callable, optional
        on_assign(line, variable, value).

    Returns
    -------
    dict
        (result index, element) -> value.
    """
    env = {"arg": args, "sqrt": np.sqrt, "atan2": np.arctan2, **ops}
    out = {}
    for k, ln in enumerate(kernel.splitlines()):
        ln = ln.strip()
        m = _RES.match(ln)
        if m:
            out[(int(m.group(1)), int(m.group(2)))] = env[m.group(3)]
            continue
        m = _SINCOS.match(ln)
        if m:
            x = env[m.group(2)]
            env[m.group(1)] = SimpleNamespace(s=float(ops["fh_sin"](x)), c=float(ops["fh_cos"](x)))
            continue
        m = _ASSIGN.match(ln)
        if not m:
            continue
        with np.errstate(all="ignore"):
            env[m.group(1)] = v = float(eval(_python(m.group(2)), env))
        if on_assign is not None:
            on_assign(k, m.group(1), v)
    return out
