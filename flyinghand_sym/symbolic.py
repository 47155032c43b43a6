"""SymbolicFunction: the unit of exchange between models, control, codegen, derivations and tests.

A function is a name (a C identifier), ordered named inputs (column matrices of SymPy symbols), an
ordered chain of intermediate definitions ``(symbol, expression)`` (shared quantities such as elbow
positions or constraint rows, evaluated in order; each may use the inputs and earlier intermediates),
ordered named outputs (SymPy matrices), a one-paragraph doc with units and the paper equation it
implements. Intermediates keep the expressions small and the generated code lean; ``expanded()``
substitutes them away when a closed form is wanted (proofs, derivations of small pieces).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import sympy as sp

from .status import KinStatus

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
ANGLE_DOMAIN_STATUS = KinStatus.ANGLE_DOMAIN.value


@dataclass(frozen=True)
class Port:
    """One named input or output: a column matrix and its meaning with unit."""

    name: str
    value: sp.ImmutableMatrix
    doc: str

    def __post_init__(self):
        v = sp.ImmutableMatrix(self.value)
        object.__setattr__(self, "value", v)

    @property
    def size(self) -> int:
        return self.value.rows * self.value.cols


@dataclass(frozen=True)
class SymbolicFunction:
    """A model or a law as SymPy: named input and output ports, the intermediate chain that shares
    subexpressions, the paper's reference, and the status codes and angle domain the C API documents.
    """
    name: str
    inputs: tuple[Port, ...]
    outputs: tuple[Port, ...]
    doc: str
    paper_ref: str
    intermediates: tuple[tuple[sp.Symbol, sp.Expr], ...] = field(default_factory=tuple)
    status_doc: str = ""
    # (input port name, lo, hi): valid calls keep that input within [lo, hi] (rad); the embedded build
    # uses it for polynomial sin/cos and reports status ANGLE_DOMAIN_STATUS outside it
    angle_domain: tuple | None = None

    def __post_init__(self):
        names = [p.name for p in self.inputs + self.outputs]
        for n in [self.name] + names:
            if not _IDENT.match(n):
                raise ValueError(f"{self.name}: '{n}' is not a C identifier")
        if len(set(names)) != len(names):
            raise ValueError(f"{self.name}: duplicate port names {names}")
        known = set().union(*(p.value.free_symbols for p in self.inputs)) if self.inputs else set()
        for s, e in self.intermediates:
            missing = e.free_symbols - known
            if missing:
                raise ValueError(f"{self.name}: intermediate {s} uses undefined {sorted(map(str, missing))}")
            known.add(s)
        for p in self.outputs:
            missing = p.value.free_symbols - known
            if missing:
                raise ValueError(f"{self.name}: output {p.name} uses undefined {sorted(map(str, missing))}")

    @property
    def has_status(self) -> bool:
        return bool(self.outputs) and self.outputs[-1].name == "status"

    def input(self, name: str) -> Port:
        return next(p for p in self.inputs if p.name == name)

    def output(self, name: str) -> Port:
        return next(p for p in self.outputs if p.name == name)

    def expanded(self, name: str) -> sp.Matrix:
        """Output ``name`` with every intermediate substituted (closed form in the inputs)."""
        expr = self.output(name).value
        for s, e in reversed(self.intermediates):
            expr = expr.xreplace({s: e})
        return expr


class Chain:
    """Builder for the intermediate chain: ``c.let('name', expr)`` returns a symbol standing for expr.

    Numbers (and expressions of inputs only) that are cheap stay inline; everything named here
    becomes one shared value in the generated code.
    """

    def __init__(self, prefix: str):
        self.prefix = prefix
        self.items: list[tuple[sp.Symbol, sp.Expr]] = []

    def let(self, name: str, expr) -> sp.Symbol:
        expr = sp.sympify(expr)
        if expr.is_Atom:
            return expr
        s = sp.Symbol(f"{self.prefix}{name}", real=True)
        self.items.append((s, expr))
        return s

    def let_matrix(self, name: str, m: sp.Matrix) -> sp.Matrix:
        out = sp.zeros(m.rows, m.cols)
        for i in range(m.rows):
            for j in range(m.cols):
                suffix = f"{i}" if m.cols == 1 else f"{i}{j}"
                out[i, j] = self.let(f"{name}{suffix}", m[i, j])
        return out

    def extend(self, other: Chain) -> None:
        self.items.extend(other.items)

    def as_tuple(self) -> tuple:
        return tuple(self.items)
