"""Text passes over CasADi's generated C: the kernels made lean for the embedded build.

Each pass takes and returns C text: NaN-propagating fmin/fmax, no null checks on the kernels' argument
and result pointers (the wrappers set them all), the meta-functions dropped, float multiplies and adds
through fh_fmul / fh_fadd (fused to fh_fma where a product is read once by a sum), selects merged, and
sin/cos of the joint angles routed through fh_sincos.
"""

from __future__ import annotations

import re

from ..symbolic import SymbolicFunction
from .c_api import KERNEL_PREFIX, kernel_name

_MUL = re.compile(r"\((a\d+)\*(a\d+)\)")
_ADD = re.compile(r"\((a\d+)\+(a\d+)\)")
_SUB = re.compile(r"\((a\d+)-(a\d+)\)")
_TWICE = re.compile(r"\(2\.\*(a\d+)\)")
_INV = re.compile(r"\(1\./(a\d+)\)")
_DIV = re.compile(r"\((a\d+)/(a\d+)\)")
_SELECT = re.compile(r"\((a\d+)\?")
_NOT = re.compile(r"\(!(a\d+)\)")
_LOGIC = re.compile(r"\((a\d+)(\|\||&&)(a\d+)\)")
_LT = re.compile(r"\((a\d+)<(a\d+)\)")
_LE = re.compile(r"\((a\d+)<=(a\d+)\)")
_MINMAX = re.compile(r"static casadi_real casadi_(fmax|fmin)\(casadi_real x, casadi_real y\) \{\n.*?\n\}\n", re.S)


def nan_propagating_minmax(text: str, fast_float: bool) -> str:
    """CasADi's casadi_fmax/casadi_fmin (C99 fmax/fmin: a NaN operand gives the other one) as the
    maximum and minimum that return NaN when either operand is NaN, so that a NaN met by a clip reaches
    the outputs, where the wrappers' finiteness test catches it, instead of leaving as a clipped value
    (``fast_float``: through fh_fmax/fh_fmin of fh_fcmp.S).

    Parameters
    ----------
    text : str
        C of the kernels.
    fast_float : bool
        Through fh_fmax / fh_fmin.

    Returns
    -------
    str
        The C after the pass.
    """
    def body(m):
        op = m.group(1)
        if fast_float:
            ret = f"fh_{op}(x, y)"
        else:
            ret = f"(x != x || x {'>' if op == 'fmax' else '<'} y) ? x : y"
        return f"static casadi_real casadi_{op}(casadi_real x, casadi_real y) {{\n  return {ret};\n}}\n"
    return _MINMAX.sub(body, text)


_STMT = re.compile(r"^(\s*)(a\d+)=(.*);$")
_FMUL = re.compile(r"fh_fmul\((a\d+),(a\d+)\)$")
_FADD = re.compile(r"fh_fadd\((-?)(a\d+),(-?)(a\d+)\)$")
_FSQ = re.compile(r"casadi_sq\((a\d+)\)$")


def _target(ln: str | None) -> str | None:
    m = _STMT.match(ln) if ln is not None else None
    return m.group(2) if m else None


def _sole_read(lines: list, i: int, keep: tuple = ()) -> int | None:
    """The line of the one read of the value that line ``i`` assigns, before its variable is assigned
    again or the kernel ends; None if it is read twice (or twice in one line) or never, or if a variable
    of ``keep`` is assigned before that read (CasADi's kernels are straight-line code of ``aN=...;``
    statements; deleted lines are None)."""
    t = _target(lines[i])
    word = re.compile(rf"\b{t}\b")
    use = None
    for j in range(i + 1, len(lines)):
        cur = lines[j]
        if cur is None:
            continue
        if cur.strip() == "}":
            break
        a = _target(cur)
        n = len(word.findall(cur.split("=", 1)[1] if a else cur))
        if n:
            if use is not None or n > 1:
                return None
            use = j
        if a in keep and a != t and use is None:
            return None
        if a == t:
            break
    return use


def fuse_multiply_add(text: str) -> str:
    """``t=fh_fmul(x,y);`` (or ``casadi_sq(x)``) ``... r=fh_fadd(t,z);`` (or ``fh_fadd(z,-t)``) ->
    ``r=fh_fma(x,y,z);`` (``fh_fma(-x,y,z)``) where the sum is the only read of t before t is assigned
    again or the kernel ends, and x and y are not assigned in between.

    Parameters
    ----------
    text : str
        C of the kernels.

    Returns
    -------
    str
        The C after the pass.
    """
    lines: list = text.split("\n")
    for i, ln in enumerate(lines):
        m = _STMT.match(ln) if ln is not None else None
        mul = (_FMUL.match(m.group(3)) or _FSQ.match(m.group(3))) if m else None
        if not mul:
            continue
        t, x = m.group(2), mul.group(1)
        y = mul.group(2) if mul.re is _FMUL else x
        use = _sole_read(lines, i, (x, y))
        if use is None:
            continue
        mu = _STMT.match(lines[use])
        add = _FADD.match(mu.group(3)) if mu else None
        if not add:
            continue
        s1, v1, s2, v2 = add.groups()
        if v1 == t and v2 != t:
            neg, other = s1, s2 + v2
        elif v2 == t and v1 != t:
            neg, other = s2, s1 + v1
        else:
            continue
        lines[use] = f"{mu.group(1)}{mu.group(2)}=fh_fma({neg}{x},{y},{other});"
        lines[i] = None
    return "\n".join(ln for ln in lines if ln is not None)


_SEL0 = re.compile(r"\(fh_nz\((a\d+)\)\?(a\d+):0\)$")
_NEG = re.compile(r"\(fh_nz\((a\d+)\)\?\(casadi_real\)0:\(casadi_real\)1\)$")


def merge_selects(text: str) -> str:
    """CasADi's if_else(c, a, b) as ``x=(c?a:0); n=!c; ... y=(n?b:0); ... r=fh_fadd(x,y);`` ->
    ``r=(n?b:x);`` (one select for two selects and an add), where that sum is the one read of y, x is
    a select on the same value of c that n negates (so x is 0 whenever n holds), and n and b are not
    assigned between y's line and the sum (_sole_read: y's line is deleted, so they are read there).

    Parameters
    ----------
    text : str
        C of the kernels.

    Returns
    -------
    str
        The C after the pass.
    """
    lines: list = text.split("\n")
    last: dict = {}  # variable -> line of its latest assignment, per kernel
    defs: list = []  # line -> that map before the line
    for ln in lines:
        defs.append(dict(last))
        if ln.strip() == "}":
            last = {}
        elif (t := _target(ln)) is not None:
            last[t] = len(defs) - 1
    for i, ln in enumerate(lines):
        m = _STMT.match(ln) if ln is not None else None
        sel = _SEL0.match(m.group(3)) if m else None
        if not sel:
            continue
        n, b = sel.groups()
        use = _sole_read(lines, i, (n, b))
        mu = _STMT.match(lines[use]) if use is not None else None
        add = _FADD.match(mu.group(3)) if mu else None
        if not add or add.group(1) or add.group(3):
            continue
        y = m.group(2)
        x = add.group(4) if add.group(2) == y else add.group(2)
        if x == y or not (x in defs[use] and n in defs[i]):
            continue
        mx, mn = _STMT.match(lines[defs[use][x]] or ""), _STMT.match(lines[defs[i][n]] or "")
        sx, neg = _SEL0.match(mx.group(3)) if mx else None, _NEG.match(mn.group(3)) if mn else None
        if not (sx and neg and sx.group(1) == neg.group(1)
                and defs[defs[use][x]].get(sx.group(1)) == defs[defs[i][n]].get(neg.group(1))):
            continue
        lines[use] = f"{mu.group(1)}{mu.group(2)}=(fh_nz({n})?{b}:{x});"
        lines[i] = None
    return "\n".join(ln for ln in lines if ln is not None)


_TRIG = re.compile(r"^(\s*)(a\d+)=(sin|cos)\((a\d+)\);$")
_LOAD = re.compile(r"^\s*(a\d+)=arg\[(\d+)\]\[(\d+)\];$")
_KERNEL_DOC = re.compile(r"^/\* (" + KERNEL_PREFIX + r"\w+):\(")


def route_sincos(text: str, fns: list[SymbolicFunction]) -> str:
    """In the kernels of functions with an angle domain, ``t=sin(x);`` / ``t=cos(x);`` where x holds an
    angle input as loaded from ``arg`` -> one ``fh_sincos`` per angle (fixed_trig.py), its two results
    kept in ``fh_scI`` for the other. Such a kernel must have no other sin/cos (they stand for the scaled
    ones: a RuntimeError says which was left).

    Parameters
    ----------
    text : str
        C of the kernels.
    fns : list of SymbolicFunction
        The functions in the kernels' order.

    Returns
    -------
    str
        The C after the pass.
    """
    port = {kernel_name(sf): [p.name for p in sf.inputs].index(sf.angle_domain[0])
            for sf in fns if sf.angle_domain is not None}
    out, angle_port, src, done, decl_at = [], None, {}, set(), None
    for ln in text.split("\n"):
        m = _KERNEL_DOC.match(ln)
        if m:
            angle_port, src, done, decl_at = port.get(m.group(1)), {}, set(), None
        elif angle_port is not None and ln.startswith("static int casadi_f"):
            decl_at = len(out) + 1
        elif angle_port is not None and ln == "}" and decl_at is not None:
            left = [x for x in out[decl_at:] if re.search(r"\b(sin|cos)\(", x)]
            if left:  # the SX call stands for a scaled sin/cos: libm would compute the wrong value
                raise RuntimeError(f"route_sincos: a sin/cos of the joint angles was not routed: {left[0].strip()}")
            if done:
                out.insert(decl_at, "  fh_sincos_t " + ", ".join(f"fh_sc{i}" for i in sorted(done)) + ";")
            angle_port, decl_at = None, None
        elif angle_port is not None:
            st, tr = _STMT.match(ln), _TRIG.match(ln)
            if tr and tr.group(4) in src:
                ind, t, fn, x = tr.groups()
                i = src[x]
                call = "" if i in done else f"{ind}fh_sc{i}=fh_sincos({x});\n"
                done.add(i)
                ln = f"{call}{ind}{t}=fh_sc{i}.{fn[0]};"
            if st:
                ld = _LOAD.match(ln)
                src.pop(st.group(2), None)
                if ld and int(ld.group(2)) == angle_port:
                    src[ld.group(1)] = int(ld.group(3))
        out.append(ln)
    return "\n".join(out)


def fast_float_ops(text: str, fuse: bool = True, merge: bool = True) -> str:
    """Route the float multiplies, adds and subtracts of CasADi's kernels (``aI=(aJ*aK);``,
    ``casadi_sq``, ``(aJ+aK)``, ``(aJ-aK)``) through fh_fmul and fh_fadd (templates/*.S: about 97 and
    110 AVR cycles instead of avr-libc's 155 and 145), a product read only by one sum through
    fh_fma (``fuse_multiply_add``), ``(2.*aJ)`` through fh_twice and ``(1./aK)``, ``(aJ/aK)`` through
    fh_finv (fh_finv.S: about 220 cycles instead of avr-libc's 505 for a divide); the truth tests of
    selects, ``!``, ``||`` and ``&&`` on the float's bits (fh_nz) instead of a float compare; CasADi's
    if_else as one select (``merge_selects``); ``sqrt`` through fh_fsqrt (about 190 cycles instead of
    avr-libc's 490).

    Parameters
    ----------
    text : str
        C of the kernels.
    fuse : bool, default True
        Fuse multiply-adds.
    merge : bool, default True
        Merge selects.

    Returns
    -------
    str
        The C after the pass.
    """
    text, n_mul = _MUL.subn(r"fh_fmul(\1,\2)", text)
    text = text.replace("return x*x;", "return fh_fmul(x,x);")
    text, n_add = _ADD.subn(r"fh_fadd(\1,\2)", text)
    text, n_sub = _SUB.subn(r"fh_fadd(\1,-\2)", text)
    text = _TWICE.sub(r"fh_twice(\1)", text)
    text = _INV.sub(r"fh_finv(\1)", text)
    text = _DIV.sub(r"fh_fmul(\1,fh_finv(\2))", text)
    text = _SELECT.sub(r"(fh_nz(\1)?", text)
    text = _NOT.sub(r"(fh_nz(\1)?(casadi_real)0:(casadi_real)1)", text)
    text = _LOGIC.sub(r"(fh_nz(\1)\2fh_nz(\3))", text)
    text = re.sub(r"\bsqrt\(", "fh_fsqrt(", text)
    text = _LT.sub(r"fh_flt(\1,\2)", text)
    text = _LE.sub(r"fh_fle(\1,\2)", text)
    if merge:
        text = merge_selects(text)
    if fuse:
        text = fuse_multiply_add(text)
    proto = ("float fh_fmul(float a, float b); /* fh_fmul.S */\n"
             "float fh_fma(float a, float b, float c); /* fh_fmul.S: a b + c */\n"
             "float fh_fadd(float a, float b); /* fh_fadd.S */\n"
             "float fh_twice(float x); /* fh_fadd.S: 2 x */\n"
             "float fh_finv(float x); /* fh_finv.S: 1 / x */\n"
             "float fh_fmax(float x, float y); /* fh_fcmp.S: the maximum, NaN if either is NaN */\n"
             "float fh_fmin(float x, float y); /* fh_fcmp.S: the minimum, NaN if either is NaN */\n"
             "float fh_flt(float x, float y); /* fh_fcmp.S: x < y as 1 or 0 */\n"
             "float fh_fsqrt(float x); /* fh_fsqrt.S: the square root, < 2.3 ulp */\n"
             "float fh_fle(float x, float y); /* fh_fcmp.S: x <= y as 1 or 0 */\n"
             "/* x != 0 on the float's bits (avr-gcc calls __nesf2 for it) */\n"
             "static inline unsigned char fh_nz(float x) {\n"
             "  union { float f; unsigned char b[4]; } u;\n"
             "  u.f = x;\n"
             "  return ((u.b[3] & 0x7F) | u.b[2] | u.b[1] | u.b[0]) != 0;\n"
             "}\n")
    if "fh_sincos(" in text:
        proto += ("typedef struct { float s, c; } fh_sincos_t;\n"
                  "fh_sincos_t fh_sincos(float x); /* fh_sincos.S: sin and cos of a joint angle */\n")
    head, sep, rest = text.partition("\nstatic ")
    return head + "\n" + proto + sep.lstrip("\n") + rest if sep else proto + text


def _top_level_items(text: str) -> list[str]:
    """Split C text into top-level items (preprocessor lines, comments, declarations, function bodies)."""
    items, cur, depth = [], [], 0
    for line in text.splitlines(keepends=True):
        if depth == 0 and not cur and (line.lstrip().startswith("#") or not line.strip()):
            items.append(line)
            continue
        cur.append(line)
        if not line.lstrip().startswith("#"):
            depth += line.count("{") - line.count("}")
        stripped = line.rstrip()
        if depth == 0 and (stripped.endswith("}") or stripped.endswith(";") or stripped.endswith("*/")):
            items.append("".join(cur))
            cur = []
    if cur:
        items.append("".join(cur))
    return items


_HELPER = re.compile(r"^casadi_real (casadi_\w+)\(")
_KERNEL = re.compile(r"^(?:/\*.*?\*/\s*)?static int casadi_f\d+\(", re.S)


_ARG_LOAD = re.compile(r"=arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0;")
_RES_STORE = re.compile(r"if \(res\[(\d+)\]!=0\) res\[\1\]\[(\d+)\]=")


def silence_unused_work(text: str) -> str:
    """Mark the work arguments CasADi gives every kernel (``iw``, ``w``, ``mem``) as used, so the library
    builds with no warning at the Arduino IDE's "All" level (-Wall -Wextra: -Wunused-parameter); a cast to
    void emits no instruction.

    Parameters
    ----------
    text : str
        CasADi C.

    Returns
    -------
    str
        The same C with ``(void)iw; (void)w; (void)mem;`` opening each kernel.
    """
    head = re.compile(r"^(static int \w+\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, "
                      r"casadi_real\* w, int mem\) \{)$", re.M)
    return head.sub(r"\1\n  (void)iw; (void)w; (void)mem;", text)


def drop_null_checks(text: str) -> str:
    """``a=arg[i]? arg[i][j] : 0;`` -> ``a=arg[i][j];`` and ``if (res[i]!=0) res[i][j]=a;`` ->
    ``res[i][j]=a;``: the kernels are called only by the public wrappers, which set every input and
    output pointer (a null test and branch per value, about 500 AVR cycles in fh_manipulator_control).

    Parameters
    ----------
    text : str
        C of the kernels.

    Returns
    -------
    str
        The C after the pass.
    """
    return _RES_STORE.sub(r"res[\1][\2]=", _ARG_LOAD.sub(r"=arg[\1][\2];", text))


def strip_meta(text: str, names: list[str]) -> str:
    """Keep CasADi's kernels, their math helpers (made static) and one entry point per kernel; drop the
    meta-functions (names, sparsities, work sizes, version), sparsity tables and the C++ guards, which
    the public API does not use and which would be unused (warnings) or cost SRAM on the AVR.

    Parameters
    ----------
    text : str
        CasADi's generated C.
    names : list of str
        The kernels' entry points to keep.

    Returns
    -------
    str
        The C after the pass.
    """
    entry = re.compile(r"^int (" + "|".join(map(re.escape, names)) + r")\(const casadi_real\*\* arg")
    text = re.sub(r"#ifdef __cplusplus\n(extern \"C\" \{\n|\} /\* extern \"C\" \*/\n)#endif\n", "", text)
    keep = []
    for item in _top_level_items(text):
        head = item.lstrip()
        if head.startswith("#") or not item.strip() or head.startswith("/*") and head.rstrip().endswith("*/") \
                and "{" not in head:
            keep.append(item)
            continue
        if _HELPER.match(head):
            keep.append("static " + item.lstrip())
        elif _KERNEL.match(head) or entry.match(head):
            keep.append(item)
    out = "".join(keep)
    return re.sub(r"\n{3,}", "\n\n", out)


