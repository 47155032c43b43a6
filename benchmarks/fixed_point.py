"""What int32 fixed point would buy on the ATmega2560: a probe of ``fh_manipulator_control``.

The float kernel's multiplies, fused multiply-adds, adds and doublings are rewritten as int32 fixed
point (``fixed_point.S``: a multiply from the top three bytes of each operand, conversions to and from
float), each value in a format of its own chosen from the largest magnitude it takes on sampled inputs
(two bits of headroom). Two scopes:

* ``core``: the statements that read the joint angles alone (the FK, the constraint rows): their range
  is set by the joint domain, so this one could become a real build with the ranges proven;
* ``all``: every multiply and add, the law's too, with formats sampled from the representative inputs.
  It is a cost probe only, not a kernel one could ship: other gains, rates or base motion overflow its
  formats, and a fixed format cannot hold a small joint rate to 1e-4. Whatever a fixed-point or
  block-floating-point kernel through avr-gcc would cost, it is not below this.

The rest (reciprocals, the square root, compares, selects, fh_sincos) stays float, with a conversion
where a value crosses. Cycles and the worst relative error against the double model are measured in
simavr on the representative inputs, with the float build measured in the same run.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from flyinghand_sym.codegen import avr
from flyinghand_sym.codegen.c_export import fixed_trig
from flyinghand_sym.codegen.catalogue import entries
from flyinghand_sym.codegen.generate import representative_vectors
from flyinghand_sym.codegen.target import ARDUINO
from flyinghand_sym.numeric.bridge import evaluate
from flyinghand_sym.testing.c_interp import EXACT_OPS, interpret

NAME = "fh_manipulator_control"
HEADROOM = 2  # bits above each value's sampled maximum
SAMPLES = 1500
_STMT = re.compile(r"^(\s*)(a\d+|fh_sc\d+)=(.*);$")
_ARITH = re.compile(r"^(fh_fadd|fh_fmul|fh_fma|fh_twice)\(((?:-?a\d+,?)+)\)$")
# the float variables whose every use went to fixed point are left declared (and some set): allowed here
PROTO = ('#pragma GCC diagnostic ignored "-Wunused-variable"\n'
         '#pragma GCC diagnostic ignored "-Wunused-but-set-variable"\n'
         "#include <stdint.h>\n"
         "int32_t fh_qmul(int32_t a, int32_t b); /* fixed_point.S: about a b / 2^32 */\n"
         "float fh_q2f(int32_t q, signed char F); /* q 2^-F */\n"
         "int32_t fh_f2q(float x, signed char F); /* trunc(x 2^F) */\n")


def _frac_bits(maxabs: float, byte: bool = False) -> int:
    """Fraction bits F of an int32 format that holds |v| <= maxabs with HEADROOM spare bits (``byte``:
    rounded down to a multiple of 8, so that every change of format is a move of whole bytes)."""
    f = 31 - HEADROOM - (math.ceil(math.log2(maxabs * (1 + 1e-9))) if maxabs > 0 else -30)
    return 8 * (f // 8) if byte else f


def _shift(expr: str, f_from: int, f_to: int) -> str:
    if f_to == f_from:
        return expr
    if f_to < f_from:
        return f"({expr}>>{f_from - f_to})" if f_from - f_to < 31 else "((int32_t)0)"  # nothing left of it
    return f"(int32_t)((uint32_t)({expr})<<{f_to - f_from})"


def sample_ranges(body: str, sf, params, n: int = SAMPLES, seed: int = 0) -> dict[int, float]:
    """max |value| each statement of ``body`` assigns: joint angles uniform on the domain, the other
    inputs the representative vectors scaled by U(0.5, 2) (rates and base motion N(0, 1), as tested)."""
    _, lo, hi = sf.angle_domain
    fns = [e.function(params) for e in entries("arduino")]
    _, L = fixed_trig(fns, ARDUINO)
    ops = {**EXACT_OPS, "fh_sin": lambda x: L * np.sin(x), "fh_cos": lambda x: L * np.cos(x)}
    vecs = representative_vectors(params, sf, 8)
    rng = np.random.default_rng(seed)
    mx: dict[int, float] = {}

    def record(line, _name, v):
        mx[line] = max(mx.get(line, 0.0), abs(v))
    for _ in range(n):
        v = vecs[rng.integers(len(vecs))]
        args = [np.asarray(v[p.name], float).reshape(-1) * rng.uniform(0.5, 2.0) for p in sf.inputs]
        for k, p in enumerate(sf.inputs):
            if p.name in ("dtheta", "a_m", "omega_m", "domega_m"):
                args[k] = rng.normal(0.0, 1.0, 3)
        args[0] = rng.uniform(lo, hi, 3)
        interpret(body, args, ops, record)
    return mx


def rewrite(body: str, ranges: dict[int, float], scope: str, byte: bool = False) -> tuple[str, dict]:
    """``body`` with its arithmetic in fixed point (``scope`` "core" or "all"; ``byte``: formats of whole
    bytes); and the counts of the fixed-point multiplies and of the conversions each way."""
    lines = body.splitlines()
    angle_only: dict[str, bool] = {}
    kind: dict[int, str] = {}
    for i, ln in enumerate(lines):
        m = _STMT.match(ln)
        if not m:
            continue
        dst, e = m.group(2), m.group(3)
        a = re.match(r"arg\[(\d+)\]", e)
        if a:
            angle_only[dst] = a.group(1) == "0"
            kind[i] = "load"
        elif re.fullmatch(r"-?[0-9.e+-]+", e):
            angle_only[dst], kind[i] = True, "literal"
        elif e.startswith("fh_sincos(") or re.fullmatch(r"fh_sc\d+\.[sc]", e):
            angle_only[dst], kind[i] = True, "trig"
        else:
            angle_only[dst] = all(angle_only.get(v, False) for v in re.findall(r"\b(a\d+)\b", e))
            fixed = _ARITH.match(e) and (scope == "all" or angle_only[dst])
            kind[i] = "arith" if fixed else "float"
    out: list[str] = []
    q: dict[str, tuple[str, int]] = {}      # variable -> its fixed-point value (name, F)
    stale: set[str] = set()                  # variables whose float is behind their fixed value
    literal: dict[str, float] = {}
    fmt: dict[str, int] = {}
    count = {"qmul": 0, "f2q": 0, "q2f": 0}
    names = iter(range(1, 1 << 30))

    def fixed_of(v: str, ind: str) -> tuple[str, int]:
        if v in q:
            return q[v]
        if v in literal:
            x = literal[v]
            F = _frac_bits(abs(x), byte)
            return f"((int32_t){math.floor(x * 2.0 ** F)}L)", F
        name = f"q{next(names)}_"
        out.append(f"{ind}int32_t {name}=fh_f2q({v},{fmt[v]});")
        count["f2q"] += 1
        q[v] = (name, fmt[v])
        return q[v]

    def float_of(v: str, ind: str) -> None:
        if v in stale:
            name, F = q[v]
            out.append(f"{ind}{v}=fh_q2f({name},{F});")
            count["q2f"] += 1
            stale.discard(v)
    for i, ln in enumerate(lines):
        m = _STMT.match(ln)
        if not m:
            for v in re.findall(r"\b(a\d+)\b", ln):
                float_of(v, "  ")
            out.append(ln)
            continue
        ind, dst, e = m.groups()
        if kind[i] != "arith":
            for v in re.findall(r"\b(a\d+)\b", e):
                float_of(v, ind)
            out.append(ln)
            q.pop(dst, None)
            stale.discard(dst)
            literal.pop(dst, None)
            if kind[i] == "literal":
                literal[dst] = float(e)
            if i in ranges:
                fmt[dst] = _frac_bits(ranges[i], byte)
            continue
        am = _ARITH.match(e)
        fn, args = am.group(1), am.group(2).split(",")
        ops = [(a.startswith("-"), *fixed_of(a.lstrip("-"), ind)) for a in args]
        fo = _frac_bits(ranges[i], byte)
        if fn == "fh_twice":
            (_, x, f), = ops
            expr = _shift(x, f - 1, fo)
        elif fn == "fh_fmul":
            (n1, x, fx), (n2, y, fy) = ops
            count["qmul"] += 1
            expr = _shift(("-" if n1 ^ n2 else "") + f"fh_qmul({x},{y})", fx + fy - 32, fo)
        else:
            if fn == "fh_fma":
                (n1, x, fx), (n2, y, fy), (n3, z, fz) = ops
                count["qmul"] += 1
                terms = [(n1 ^ n2, f"fh_qmul({x},{y})", fx + fy - 32), (n3, z, fz)]
            else:
                terms = [(n, x, f) for n, x, f in ops]
            fs = min(fo, *(f for _, _, f in terms))
            (s1, t1, f1), (s2, t2, f2) = terms
            a1, a2 = _shift(t1, f1, fs), _shift(t2, f2, fs)
            expr = _shift({(False, False): f"({a1}+{a2})", (False, True): f"({a1}-{a2})",
                           (True, False): f"({a2}-{a1})", (True, True): f"(-{a1}-{a2})"}[(s1, s2)], fs, fo)
        name = f"q{next(names)}_"
        out.append(f"{ind}int32_t {name}={expr};")
        q[dst], fmt[dst] = (name, fo), fo
        stale.add(dst)
        literal.pop(dst, None)
    return "\n".join(out), count


def _transform(body_new: str):
    def apply(files: dict) -> dict:
        files = dict(files)
        t = files["src/fh_kernels.c"]
        s = t.index(f"/* fhk_{NAME[3:]}:")
        b0, b1 = t.index("static int casadi_f", s), t.index("\n}\n", t.index("static int casadi_f", s))
        i = t.index("typedef struct { float s, c; } fh_sincos_t;")
        files["src/fh_kernels.c"] = (t[:i] + PROTO + t[i:b0] + body_new + t[b1:])
        files["src/fh_fixed.S"] = (Path(__file__).with_name("fixed_point.S")).read_text()
        return files
    return apply


def _measure(params, out: Path, transform=None) -> dict:
    bench = avr.build_bench(params, out, transform=transform)
    sf = next(f for f in bench.fns if f.name == NAME)
    rng = np.random.default_rng(7)
    vecs = representative_vectors(params, sf, 8)
    for v in vecs:
        for k in ("dtheta", "a_m", "omega_m", "domega_m"):
            v[k] = rng.normal(0.0, 1.0, 3)
    worst, cycles = 0.0, 0
    for v, r in zip(vecs, avr.run_vectors(bench, NAME, vecs)):
        ref = evaluate(sf, **avr.float32_inputs(sf, v))
        for p in sf.outputs:
            if p.name != "status":
                e = ref[p.name]
                worst = max(worst, float(np.max(np.abs(r.outputs[p.name] - e)) / max(np.max(np.abs(e)), 1e-30)))
        cycles = max(cycles, r.cycles)
    return {"cycles": cycles, "rel_error": worst, "flash_bytes": bench.library.flash_bytes}


def probe(params, out: Path) -> dict:
    """{"float": ..., "core": ..., "all": ..., "all_bytes": ...}: cycles (worst of the representative inputs), the worst
    relative error against the double model, flash, and the fixed-point operation counts."""
    from flyinghand_sym.codegen.arduino import arduino_files

    text = arduino_files(params)["src/fh_kernels.c"]
    s = text.index(f"/* fhk_{NAME[3:]}:")
    body = text[text.index("static int casadi_f", s):text.index("\n}\n", text.index("static int casadi_f", s))]
    sf = next(e.function(params) for e in entries("arduino") if e.name == NAME)
    ranges = sample_ranges(body, sf, params)
    res = {"float": _measure(params, out / "float")}
    for key, scope, byte in (("core", "core", False), ("all", "all", False), ("all_bytes", "all", True)):
        new, count = rewrite(body, ranges, scope, byte)
        res[key] = {**_measure(params, out / key, _transform(new)), **count}
    return res


def section(r: dict) -> str:
    """BENCHMARKS.md's section on the probe, from ``probe``'s results (and the gripper's cycles)."""
    fp = r.get("fixed_point")
    g = r.get("avr", {}).get("fh_gripper_control")
    g = g.get("cycles") if isinstance(g, dict) else g
    if not fp or not g:
        return ""
    f = fp["float"]
    rows = []
    for key, what in (("float", "this library (float)"), ("core", "the angle-only statements in fixed point"),
                      ("all", "every multiply and add in fixed point (a cost probe: sampled formats)"),
                      ("all_bytes", "the same with formats of whole bytes (shifts are moves)")):
        v = fp[key]
        ops = f"{v['qmul']} / {v['f2q']} / {v['q2f']}" if "qmul" in v else "-"
        rows.append(f"| {what} | {v['cycles']:,} ({v['cycles'] / f['cycles']:.2f}x) | {v['cycles'] + g:,} | "
                    f"{v['rel_error']:.1e} | {v['flash_bytes']:,} | {ops} |")
    a, ab = fp["all"], fp["all_bytes"]
    return f"""## Fixed point, probed (`benchmarks/fixed_point.py`)

Would integer arithmetic reach the 16,000 cycles? The probe rewrites `fh_manipulator_control`'s float
multiplies, fused multiply-adds, adds and doublings as int32 fixed point (`benchmarks/fixed_point.S`: a
multiply from the top three bytes of each operand, conversions to and from float; each value in a format
of its own from the largest magnitude it takes on {SAMPLES:,} sampled inputs, two bits of headroom) and
measures it in simavr in the same run, on the representative inputs, against the double model. The
reciprocals, the square root, the compares, the selects and `fh_sincos` stay float.

| kernel | cycles (against float) | with the gripper's {g:,} | worst relative error | library flash (B) | fixed multiplies / conversions to / from fixed |
|---|---|---|---|---|---|
{chr(10).join(rows)}

The second row could become a real build (the joint domain bounds those values). The third is a bound
from below, not a kernel one could ship: other gains, rates or base motion overflow its formats, and a
fixed format cannot hold a small joint rate to 1e-4 (a block-floating-point kernel would add exponent
work to it). Even so the manipulator step costs {a['cycles']:,} cycles, and with the gripper
{a['cycles'] + g:,} against the goal's 16,000. With formats of whole bytes, so that no change of format
costs a bit-by-bit shift, it still costs {ab['cycles']:,} ({ab['cycles'] + g:,} with the gripper), and the
precision the rounding of the formats throws away leaves an error of {ab['rel_error']:.1e}. Through avr-gcc the multiplies remain ({a['qmul']} calls of
about 65 cycles with the call and return by their instruction timings, against `fh_fmul`'s 97), each change of format is a shift that avr-gcc
loops bit by bit, and every value that meets a float operation is converted. What would remain is a
code generator of our own for the AVR (values in registers across the kernel, the formats chosen so
that shifts fall on bytes).

"""
