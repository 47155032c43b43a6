"""What a user would otherwise pick, against our generated C, measured in the same run.

For the delta FK, the Jacobian, the manipulator's impedance law and the quadrotor dynamics:
- SymForce (C++ with Eigen) generated from the same SymPy expressions (the chain substituted forward,
  so SymForce sees the shared subexpressions; Piecewise written as SymForce's branchless selects,
  which is how SymForce expresses branches);
- sympy.printing.c (``sympy.ccode``) of the same expressions, our intermediates as C statements;
- plain CasADi: the same SX expressions through CasADi's code generator with its defaults (no CSE, no
  polynomial sin/cos, ``casadi_int`` long long), the way the CasADi documentation generates C;
- CasADi with automatic differentiation (the Jacobian and the impedance law): the same closed-form FK
  in SX and its Jacobian by ``ca.jacobian``, which is how a CasADi user gets J, with the same defaults.
Host: ns per call in one C++ executable that also times our generated C. AVR (ATmega2560, float, simavr):
cycles per call, flash and static SRAM of the sympy and plain CasADi variants against our Arduino build.
"""

from __future__ import annotations

import os
import re
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np
import sympy as sp

from flyinghand_sym.codegen import avr
from flyinghand_sym.codegen.c_export import library_files
from flyinghand_sym.codegen.catalogue import entry
from flyinghand_sym.codegen.generate import representative_vectors
from flyinghand_sym.codegen.target import HOST
from flyinghand_sym.fileio import write_tree
from flyinghand_sym.numeric.bridge import op_count, translate

PEER_FUNCS = ["fh_delta_fk", "fh_delta_jacobian", "fh_manipulator_control", "fh_quad_dynamics"]
SYMFORCE_TIMEOUT_S = 120


def _flat(sf):
    ins = [s for p in sf.inputs for s in p.value]
    outs = [p.value[i, j] for p in sf.outputs for j in range(p.value.cols) for i in range(p.value.rows)]
    return ins, outs


def _cname(s) -> str:
    return re.sub(r"[^A-Za-z0-9_]", "_", str(s))


def sympy_c(sf, real: str) -> tuple[str, int]:
    """``void sp_<name>(const real *x, real *y)`` by sympy.ccode, and sympy's op count of the same."""
    ins, outs = _flat(sf)
    lines = [f"void sp_{sf.name}(const {real} *x, {real} *y) {{"]
    for i, s in enumerate(ins):
        lines.append(f"  const {real} {_cname(s)} = x[{i}];")
    sub = {s: sp.Symbol(_cname(s)) for s in ins}
    ops = 0
    for s, e in sf.intermediates:
        sub[s] = sp.Symbol(_cname(s))
        e2 = e.xreplace(sub)
        ops += sp.count_ops(e2)
        lines.append(f"  const {real} {_cname(s)} = {sp.ccode(e2, standard='c99')};")
    for k, e in enumerate(outs):
        e2 = sp.sympify(e).xreplace(sub)
        ops += sp.count_ops(e2)
        lines.append(f"  y[{k}] = {sp.ccode(e2, standard='c99')};")
    lines.append("}")
    return "#include <math.h>\n" + "\n".join(lines) + "\n", int(ops)


def plain_casadi(sf, real: str) -> tuple[str, int, ca.Function]:
    """CasADi's code generator with its default options on the same SX (no CSE, libm trig)."""
    sx_in, sx_out = translate(sf)
    return _casadi_c(ca.Function(f"pc_{sf.name}", sx_in, sx_out), real)


def _casadi_c(f: ca.Function, real: str) -> tuple[str, int, ca.Function]:
    """CasADi's C of ``f`` with its default options (``real`` as casadi_real), its op count, f."""
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{f.name()}.c", {"casadi_real": real, "with_header": False})
        cg.add(f)
        cg.generate(tmp + os.sep)
        text = (Path(tmp) / f"{f.name()}.c").read_text()
    return text, op_count(f), f


AD_FUNCS = ("fh_delta_jacobian", "fh_manipulator_control")


def _cross(a, b):
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def casadi_ad(params, sf, real: str) -> tuple[str, int, ca.Function]:
    """What a CasADi user writes for the Jacobian: the same closed-form FK in SX and J = ca.jacobian(p,
    theta) by automatic differentiation; for the impedance law the same law on that J (paper (8)-(10):
    f = -K (p - p*) - D p' - (m + m_payload) g_m + m a_base, tau = J^T f clipped; status: the FK's, no
    singularity test). CasADi's code generator with its defaults, as ``plain_casadi``."""
    from flyinghand_sym.models import delta as dm

    d = params.manipulator
    fk_in, fk_out = translate(dm.delta_fk(d))
    sx_in = [ca.SX.sym(p.name, p.size) for p in sf.inputs]
    theta = sx_in[0]
    p, status = (ca.substitute(o, fk_in[0], theta) for o in fk_out)
    J = ca.jacobian(p, theta)
    if sf.name == "fh_delta_jacobian":
        outs = [ca.vec(J), status]
    else:
        dtheta, p_ref, K, D, g_m, a_m, w, dw, m_pl = sx_in[1:]
        m, tmax = float(d.mass), float(d.max_motor_torque)
        dp = ca.mtimes(J, dtheta)
        a_base = a_m + _cross(dw, p) + _cross(w, _cross(w, p) + 2 * dp)
        f = -K * (p - p_ref) - D * dp - (m + m_pl) * g_m + m * a_base
        tau_raw = ca.mtimes(J.T, f)
        tau = ca.fmin(ca.fmax(tau_raw, -tmax), tmax)
        sat = ca.if_else(ca.mmax(ca.fabs(tau_raw)) > tmax, 1, 0)
        outs = [tau, p, dp, sat, status]
    return _casadi_c(ca.Function(f"ad_{sf.name}", sx_in, outs), real)


def symforce_cpp(sf, out: Path) -> dict:
    """SymForce C++ of the same expressions: (header path, SymForce's op count, generation time). Two
    processes: SymForce's branchless selects are built with its SymPy API on each intermediate (in terms
    of the earlier ones, no substitution: SymPy would query assumptions of every substituted relational),
    then the chain is substituted forward and generated with its SymEngine API (SymForce's default)."""
    out.mkdir(parents=True, exist_ok=True)
    pkl = out / f"{sf.name}.pkl"
    head = '''
import sys, time, json, pickle
sys.setrecursionlimit(100000)
import symforce
symforce.set_symbolic_api(@API@)
symforce.set_epsilon_to_number()
import symforce.symbolic as sf
t = time.perf_counter()
'''
    stage1 = head.replace("@API@", "'sympy'") + f'''
from peers import branchless_chain
from flyinghand_sym.params import load_params
from flyinghand_sym.codegen.catalogue import entry
fn = entry({sf.name!r}).function(load_params())
with open({str(pkl)!r}, "wb") as fh:
    pickle.dump(branchless_chain(fn, sf), fh)
print(json.dumps({{"seconds": time.perf_counter() - t}}))
'''
    stage2 = head.replace("@API@", "'symengine'") + f'''
import symengine as se
from symforce import codegen
from symforce.codegen import CppConfig
from symforce.values import Values
with open({str(pkl)!r}, "rb") as fh:
    ins, chain, outs = pickle.load(fh)
X = sf.Matrix(len(ins), 1).symbolic("x")
val = {{se.sympify(s): X[i] for i, s in enumerate(ins)}}
for s, e in chain:
    val[se.sympify(s)] = se.sympify(e).xreplace(val)
y = sf.Matrix([se.sympify(o).xreplace(val) for o in outs])
cg = codegen.Codegen(inputs=Values(x=X), outputs=Values(y=y), config=CppConfig(), name={("sf_" + sf.name)!r})
data = cg.generate_function(output_dir={str(out)!r}, skip_directory_nesting=True)
print(json.dumps({{"header": str(data.generated_files[0]), "seconds": time.perf_counter() - t}}))
'''
    t0 = time.perf_counter()
    info = {}
    for code in (stage1, stage2):
        left = SYMFORCE_TIMEOUT_S - (time.perf_counter() - t0)
        try:
            env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(Path(__file__).parent),
                                                                               os.environ.get("PYTHONPATH")])))
            r = subprocess.run(["python", "-c", code], capture_output=True, text=True, timeout=max(left, 1.0),
                               env=env)
        except subprocess.TimeoutExpired:
            return {"error": f"SymForce did not finish in {SYMFORCE_TIMEOUT_S} s"}
        if r.returncode != 0:
            return {"error": (r.stderr.strip().splitlines() or ["failed"])[-1][:200]}
        import json
        info = json.loads(r.stdout.strip().splitlines()[-1])
    info["seconds"] = time.perf_counter() - t0
    text = Path(info["header"]).read_text()
    m = re.search(r"Total ops: (\d+)", text)
    info["ops"] = int(m.group(1)) if m else None
    return info


def branchless_chain(fn, sf_mod):
    """(inputs, [(intermediate, its expression)], outputs) of ``fn`` with Piecewise, relationals and
    logic as SymForce's branchless selects, each in terms of the inputs and the earlier intermediates."""
    memo = {}
    ins, outs = _flat(fn)
    chain = [(s, _branchless(e, sf_mod, memo)) for s, e in fn.intermediates]
    return ins, chain, [_branchless(sp.sympify(e), sf_mod, memo) for e in outs]


def _branchless(e, sfm, memo):
    if e in memo:
        return memo[e]
    if isinstance(e, sp.Piecewise):
        out = _branchless(e.args[-1][0], sfm, memo)
        for val, cond in reversed(e.args[:-1]):
            out = out + (_branchless(val, sfm, memo) - out) * _indicator(cond, sfm, memo)
    elif e.args and not isinstance(e, sp.Symbol):
        out = e.func(*[_branchless(a, sfm, memo) for a in e.args])
    else:
        out = e
    memo[e] = out
    return out


def _indicator(c, sfm, memo):
    if c is sp.true:
        return sp.Integer(1)
    if c is sp.false:
        return sp.Integer(0)
    b = lambda x: _branchless(x, sfm, memo)  # noqa: E731
    if isinstance(c, sp.GreaterThan):
        return sfm.is_nonnegative(b(c.lhs - c.rhs))
    if isinstance(c, sp.StrictGreaterThan):
        return sfm.is_positive(b(c.lhs - c.rhs))
    if isinstance(c, sp.LessThan):
        return sfm.is_nonnegative(b(c.rhs - c.lhs))
    if isinstance(c, sp.StrictLessThan):
        return sfm.is_positive(b(c.rhs - c.lhs))
    if isinstance(c, (sp.Or, sp.And)):
        op = sfm.logical_or if isinstance(c, sp.Or) else sfm.logical_and
        r = _indicator(c.args[0], sfm, memo)
        for a in c.args[1:]:
            r = op(r, _indicator(a, sfm, memo), unsafe=True)
        return r
    if isinstance(c, sp.Not):
        return sfm.logical_not(_indicator(c.args[0], sfm, memo), unsafe=True)
    if isinstance(c, sp.ITE):
        a, t, f = (_indicator(x, sfm, memo) for x in c.args)
        return a * t + (1 - a) * f
    raise TypeError(f"condition {type(c).__name__}")


def _vector(params, sf):
    vec = representative_vectors(params, sf, 1)[0]
    return np.concatenate([np.asarray(vec[p.name], float).reshape(-1) for p in sf.inputs])


def host_bench(params, out: Path, n_calls: int = 100000) -> dict:
    """ns per call of ours, sympy C, plain CasADi and SymForce in one C++ executable (best of 5)."""
    out.mkdir(parents=True, exist_ok=True)
    write_tree(out / "ours", library_files(HOST, params))
    res = {}
    srcs, decls, body = [], [], []
    for name in PEER_FUNCS:
        sf = entry(name).function(params)
        x = _vector(params, sf)
        n_out = sum(p.size for p in sf.outputs)
        text, sp_ops = sympy_c(sf, "double")
        (out / f"sp_{name}.c").write_text(text)
        ptext, pc_ops, pf = plain_casadi(sf, "double")
        (out / f"pc_{name}.c").write_text(ptext)
        srcs += [out / f"sp_{name}.c", out / f"pc_{name}.c"]
        if name in AD_FUNCS:
            atext, ad_ops, af = casadi_ad(params, sf, "double")
            (out / f"ad_{name}.c").write_text(atext)
            srcs.append(out / f"ad_{name}.c")
        t0 = time.perf_counter()
        sym = symforce_cpp(sf, out / "symforce")
        res[name] = {"sympy_ops": sp_ops, "plain_casadi_ops": pc_ops, "symforce": sym}
        if name in AD_FUNCS:
            res[name]["casadi_ad_ops"] = ad_ops
            decls.append(f'extern "C" int ad_{name}(const double** arg, double** res, long long int* iw, double* w, '
                         'int mem);')
        decls += [f'extern "C" int fhk_{name[3:]}(const double** arg, double** res, int* iw, double* w, int mem);',
                  f'extern "C" void sp_{name}(const double *x, double *y);',
                  f'extern "C" int pc_{name}(const double** arg, double** res, long long int* iw, double* w, int mem);']
        xs = ", ".join(repr(float(v)) for v in x)
        n_cmp = sf.outputs[0].size  # the first output port (p_e_m, J, tau, x'): compared with ours
        body.append(f"  {{ static double x[{x.size}] = {{{xs}}}; static double y[{n_out}]; static double yo[{n_out}];")
        args, k = [], 0
        for p in sf.inputs:
            args.append(f"x[{k}]" if p.size == 1 else f"x + {k}")
            k += p.size
        k = 0
        for p in sf.outputs:
            if p.name != "status":
                args.append(f"yo + {k}")
            k += p.size
        body.append(f"    time_it(\"{name} ours\", [&]{{ sink += {name}({', '.join(args)}); sink += yo[0]; }});")
        # our kernel alone (no output checks, status or zeroing), called as plain CasADi is below
        offs = np.cumsum([0] + [p.size for p in sf.inputs])
        oofs = np.cumsum([0] + [p.size for p in sf.outputs])
        body.append(f"    const double* arg[{len(sf.inputs)}] = {{{', '.join(f'x + {o}' for o in offs[:-1])}}};")
        body.append(f"    double* res[{len(sf.outputs)}] = {{{', '.join(f'y + {o}' for o in oofs[:-1])}}};")
        body.append(f"    time_it(\"{name} ours_kernel\", "
                    f"[&]{{ sink += fhk_{name[3:]}(arg, res, 0, 0, 0); sink += y[0]; }});")
        cmp = f"diff(\"{name}\", \"%s\", y, yo, {n_cmp})"
        body.append(f"    time_it(\"{name} sympy\", [&]{{ sp_{name}(x, y); sink += y[0]; }}); {cmp % 'sympy'};")
        # plain CasADi: the same argument pointers per input port, work vectors of its sizes
        body.append(f"    static long long int iw[{max(1, pf.sz_iw())}]; static double w[{max(1, pf.sz_w())}];")
        body.append(f"    time_it(\"{name} plain_casadi\", [&]{{ pc_{name}(arg, res, iw, w, 0); sink += y[0]; }}); "
                    f"{cmp % 'plain_casadi'};")
        if name in AD_FUNCS:
            body.append(f"    {{ static long long int aiw[{max(1, af.sz_iw())}]; "
                        f"static double aw[{max(1, af.sz_w())}];")
            body.append(f"      time_it(\"{name} casadi_ad\", "
                        f"[&]{{ ad_{name}(arg, res, aiw, aw, 0); sink += y[0]; }}); "
                        f"{cmp % 'casadi_ad'}; }}")
        if "header" in sym:
            decls.append(f'#include "{sym["header"]}"')
            cls = "".join(w.capitalize() for w in ("sf_" + name).split("_"))
            body.append("    "
                        f"{{ Eigen::Matrix<double, {x.size}, 1> xv; for (int i = 0; i < {x.size}; ++i) xv[i] = x[i];")
            body.append(f"      Eigen::Matrix<double, {n_out}, 1> yv;")
            body.append(f"      time_it(\"{name} symforce\", [&]{{ sym::{cls}<double>(xv, &yv); sink += yv[0]; }});")
            body.append(f"      for (int i = 0; i < {n_out}; ++i) y[i] = yv[i]; {cmp % 'symforce'}; }}")
        body.append("  }")
        res[name]["symforce_generate_s"] = time.perf_counter() - t0
    main = ["#include <chrono>", "#include <cmath>", "#include <cstdio>", "#include <Eigen/Dense>", "extern \"C\" {",
            '#include "flyinghand.h"', "}", *decls, "volatile double sink;",
            "template <class F> void time_it(const char* what, F f) {", "  double best = 1e30;",
            "  for (int r = 0; r < 5; ++r) {", "    auto t0 = std::chrono::steady_clock::now();",
            f"    for (int i = 0; i < {n_calls}; ++i) f();",
            "    double ns = std::chrono::duration<double, std::nano>(std::chrono::steady_clock::now() - t0).count()"
            f" / {n_calls};", "    if (ns < best) best = ns;", "  }", '  std::printf("%s %.2f\\n", what, best);', "}",
            "void diff(const char* name, const char* kind, const double* y, const double* yo, int n) {",
            "  double d = 0, s = 0;",
            "  for (int i = 0; i < n; ++i) { double e = y[i] - yo[i]; d += e * e; s += yo[i] * yo[i]; }",
            '  std::printf("%s %s_rel_diff %.3g\\n", name, kind, std::sqrt(d / (s > 0 ? s : 1)));', "}",
            "int main() {", *body, "  return 0;", "}"]
    (out / "peers_main.cpp").write_text("\n".join(main) + "\n")
    objs = []
    for c in sorted((out / "ours").glob("*.c")) + srcs:
        o = out / (c.stem + ".o")
        subprocess.run(["gcc", "-O2", "-w", f"-I{out / 'ours'}", "-c", str(c), "-o", str(o)], check=True)
        objs.append(o)
    exe = out / "peers"
    subprocess.run(["g++", "-O2", "-std=c++17", "-w", "-I/usr/include/eigen3", f"-I{out / 'ours'}",
                    str(out / "peers_main.cpp"), *map(str, objs), "-o", str(exe), "-lm"], check=True)
    for line in subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.splitlines():
        name, kind, v = line.split()
        res[name][kind if kind.endswith("_rel_diff") else f"{kind}_ns"] = float(v)
    return res


def avr_bench(params, out: Path) -> dict:
    """Cycles (simavr), flash and static SRAM of the sympy C and plain CasADi variants (float) on the
    ATmega2560, each called once between the harness's markers."""
    out.mkdir(parents=True, exist_ok=True)
    harness = avr.build_harness(out)
    res = {}
    for name in PEER_FUNCS:
        sf = entry(name).function(params)
        x = _vector(params, sf)
        n_out = sum(p.size for p in sf.outputs)
        res[name] = {}
        sp_text, _ = sympy_c(sf, "float")
        pc_text, _, pf = plain_casadi(sf, "float")
        offs = np.cumsum([0] + [p.size for p in sf.inputs])
        oofs = np.cumsum([0] + [p.size for p in sf.outputs])
        xs = ", ".join(f"{float(v)!r}f" for v in x)
        def casadi_call(prefix, fn):
            return (f"{{ const float* arg[{len(sf.inputs)}] = {{{', '.join(f'x + {o}' for o in offs[:-1])}}}; "
                    f"float* res[{len(sf.outputs)}] = {{{', '.join(f'y + {o}' for o in oofs[:-1])}}}; "
                    f"static long long int iw[{max(1, fn.sz_iw())}]; static float w[{max(1, fn.sz_w())}]; "
                    f"{prefix}_{name}(arg, res, iw, w, 0); }}")
        proto = "int {}_{}(const float** arg, float** res, long long int* iw, float* w, int mem);"
        calls = {
            "sympy": (sp_text, f"void sp_{name}(const float *x, float *y);", f"sp_{name}(x, y);"),
            "plain_casadi": (pc_text, proto.format("pc", name), casadi_call("pc", pf)),
        }
        if name in AD_FUNCS:
            ad_text, _, af = casadi_ad(params, sf, "float")
            calls["casadi_ad"] = (ad_text, proto.format("ad", name), casadi_call("ad", af))
        for kind, (text, decl, call) in calls.items():
            d = out / f"{kind}_{name}"
            d.mkdir(exist_ok=True)
            (d / "peer.c").write_text(text)
            (d / "main.c").write_text("\n".join([
                "#include <avr/io.h>", "#include <avr/interrupt.h>", "#include <avr/sleep.h>", decl,
                "volatile float sink;", "int main(void) {", f"  float x[{x.size}] = {{{xs}}};", f"  float y[{n_out}];",
                "  unsigned char i;", f"  GPIOR0 = 1; {call} GPIOR0 = 2;",
                f"  for (i = 0; i < {n_out}; ++i) sink = y[i];", "  cli(); sleep_enable(); sleep_cpu(); return 0;",
                "}"]) + "\n")
            try:
                avr.compile_object(d / "peer.c", d / "peer.o", warnings_are_errors=False)
            except avr.ToolchainError as e:
                res[name][kind] = {"error": str(e)[:200]}
                continue
            avr.compile_object(d / "main.c", d / "main.o", warnings_are_errors=False)
            try:
                elf = avr.link_firmware(d / "fw.elf", [d / "main.o", d / "peer.o"])
            except avr.ToolchainError as e:
                res[name][kind] = {"error": str(e)[:200]}
                continue
            size = subprocess.run(["avr-size", "-A", str(d / "peer.o")], capture_output=True, text=True,
                                  check=True).stdout
            sec = {ln.split()[0]: int(ln.split()[1]) for ln in size.splitlines()
                   if ln.startswith(".") and len(ln.split()) >= 2}
            flash = sum(v for k, v in sec.items() if k.startswith((".text", ".rodata", ".progmem")))
            sram = sum(v for k, v in sec.items() if k.startswith((".data", ".bss")))
            calls = avr.run_harness(harness, elf)
            cycles, stack = calls[0][:2] if calls else (None, None)
            res[name][kind] = {"cycles": cycles, "stack_bytes": stack,
                               "flash_bytes": flash, "sram_bytes": sram}
    return res
