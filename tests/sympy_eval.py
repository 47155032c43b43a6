"""An evaluation of a SymbolicFunction that does not go through CasADi: SymPy's own Python printer
(math module) over the intermediate chain. The independent reference for the generated code."""

from __future__ import annotations

import math

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter


class _Printer(PythonCodePrinter):
    def _print_Max(self, e):
        return "max(" + ", ".join(self._print(a) for a in e.args) + ")"

    def _print_Min(self, e):
        return "min(" + ", ".join(self._print(a) for a in e.args) + ")"


_cache: dict = {}


def _compile(sf):
    key = id(sf)
    if key in _cache:
        return _cache[key][1]
    pr = _Printer({"fully_qualified_modules": True})
    names = {}
    lines = []
    args = []
    for i, port in enumerate(sf.inputs):
        args.append(f"in{i}")
        m = port.value  # column-major, as the C API and CasADi take a matrix input
        flat = [m[r, c] for c in range(m.cols) for r in range(m.rows)]
        for j, s in enumerate(flat):
            names[s] = f"in{i}[{j}]"
    def rename(e):
        return e.xreplace({s: sp.Symbol(n.replace("[", "_").replace("]", "")) for s, n in names.items()})
    for i, port in enumerate(sf.inputs):
        for j in range(port.size):
            lines.append(f"    in{i}_{j} = in{i}[{j}]")
    inter = {}
    for k, (s, e) in enumerate(sf.intermediates):
        v = f"t{k}"
        inter[s] = sp.Symbol(v)
        lines.append(f"    {v} = {pr.doprint(rename(e.xreplace(inter)))}")
    outs = []
    for port in sf.outputs:
        m = port.value
        cells = [m[i, j] for j in range(m.cols) for i in range(m.rows)]
        outs.append("[" + ", ".join(pr.doprint(rename(sp.sympify(c).xreplace(inter))) for c in cells) + "]")
    src = f"def f({', '.join(args)}):\n" + "\n".join(lines) + f"\n    return [{', '.join(outs)}]\n"
    ns = {"math": math}
    exec(src, ns)  # noqa: S102 - code printed by SymPy from our own model
    _cache[key] = (sf, ns["f"])
    return ns["f"]


def sympy_evaluate(sf, **inputs) -> dict[str, np.ndarray]:
    f = _compile(sf)
    args = [[float(x) for x in np.asarray(inputs[p.name], float).reshape(-1)] for p in sf.inputs]
    res = f(*args)
    return {p.name: np.array(r, dtype=float) for p, r in zip(sf.outputs, res)}
