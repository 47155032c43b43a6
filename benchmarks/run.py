"""flyinghand_sym benchmarks: after `bash scripts/setup.sh`, run `python benchmarks/run.py`
(writes BENCHMARKS.md and benchmarks/results.json; `--render` rewrites BENCHMARKS.md from the JSON).

Measured in one run on one machine, each figure next to a baseline from the same run:
1. host ns per call of the generated C (double) against the CasADi Function called from Python and a
   `sympy.lambdify` (cse=True) of the same expressions, on the same inputs;
2. the AVR figures (cycles, flash, SRAM, peak stack per call, simavr on the ATmega2560) of the Arduino
   build against the same kernels with libm sin/cos, and the budgets of the foundation issue;
3. cold `flyinghand generate` (a fresh process, the whole catalogue, the AVR build and simavr runs);
4. the compiled mission simulation against the same plant with solve_ivp + sympy.lambdify
   (`benchmarks/sim_baseline.py`);
5. the peers a user would otherwise pick (SymForce, sympy.printing.c, plain CasADi codegen) for the
   same functions, host and AVR (`benchmarks/peers.py`).
The peers need `pip install -e .[bench]` (SymForce) and `apt-get install -y libeigen3-dev g++` (SymForce's
C++ needs Eigen). Timings are medians of repeats; machines here are shared and noisy, so read the ratios.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import fixed_point  # benchmarks/fixed_point.py (a script's folder is on its import path)
import numpy as np

from flyinghand_sym.codegen import avr
from flyinghand_sym.codegen.c_export import kernel_function, library_files
from flyinghand_sym.codegen.catalogue import entries
from flyinghand_sym.codegen.fit import AVR_BUDGET
from flyinghand_sym.codegen.generate import representative_vectors
from flyinghand_sym.codegen.target import ARDUINO, ARDUINO_LIBFLOAT, ARDUINO_LIBM, HOST
from flyinghand_sym.fileio import write_atomic, write_tree
from flyinghand_sym.numeric.bridge import op_count, to_casadi
from flyinghand_sym.params import load_params
from flyinghand_sym.testing.host import HOST_CFLAGS

ROOT = Path(__file__).resolve().parents[1]

BENCH_FUNCS = ["fh_delta_ik", "fh_delta_fk", "fh_delta_jacobian", "fh_manipulator_control", "fh_delta_forward_dynamics",
               "fh_quad_mixer", "fh_quad_allocate", "fh_quad_dynamics", "fh_uav_control", "fh_attitude_control",
               "fh_gripper_control", "fh_contact_force", "fh_grasp_matrix", "fh_gripper_dynamics"]


def numpy_quad_dynamics(params):
    """A hand-written NumPy implementation of the quadrotor model (1): the peer a user would write."""
    from flyinghand_sym.frames import rpy_matrix
    from flyinghand_sym.models.quadrotor import rotor_geometry

    q_p = params.quadrotor
    m, g = q_p.mass, params.environment.gravity
    J = np.diag(q_p.inertia)
    Jinv = np.linalg.inv(J)
    rot = rotor_geometry(q_p)                  # thrust along -z_b at (x, y): moment (-y f, x f, s c f)
    B = np.array([-rot["position"][:, 1], rot["position"][:, 0], -rot["moment"] * rot["axis"][:, 2]])
    R_m_b, p_m_b = rpy_matrix(params.mount.rpy_m_b), np.array(params.mount.p_m_b)
    spin = rot["spin"]
    e_z = np.array([0.0, 0.0, 1.0])

    def f(p, v, q, w, thrust, f_man, M_man):
        qw, qx, qy, qz = q / np.linalg.norm(q)
        R = np.array([[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
                      [2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)],
                      [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)]])
        f_b = R_m_b @ f_man
        vdot = g * e_z + (R @ (-thrust.sum() * e_z) + R @ f_b) / m
        omega_r = spin @ np.sqrt(np.maximum(thrust, 0) / q_p.thrust_coefficient)
        M = (-np.cross(w, J @ w) - np.cross(w, q_p.rotor_inertia * omega_r * e_z) + B @ thrust + R_m_b @ M_man
             + np.cross(p_m_b, f_b))
        qw_, qx_, qy_, qz_ = q
        qdot = 0.5 * np.array([-qx_ * w[0] - qy_ * w[1] - qz_ * w[2], qw_ * w[0] + qy_ * w[2] - qz_ * w[1],
                               qw_ * w[1] - qx_ * w[2] + qz_ * w[0], qw_ * w[2] + qx_ * w[1] - qy_ * w[0]])
        return np.concatenate([v, vdot, qdot, Jinv @ M])
    return f


def numpy_bench(params) -> dict:
    sf = next(e.function(params) for e in entries("host") if e.name == "fh_quad_dynamics")
    vec = representative_vectors(params, sf, 1)[0]
    args = [np.asarray(vec[p.name], float).reshape(-1) for p in sf.inputs]
    args[4] = np.abs(args[4]) + 3.0  # rotor thrusts around hover
    f = numpy_quad_dynamics(params)
    n = 2000
    t = min(timeit.repeat(lambda: f(*args), number=n, repeat=5)) / n
    ref = np.asarray(to_casadi(sf)(*args)).reshape(-1)
    return {"fh_quad_dynamics_us": t * 1e6, "agree": bool(np.allclose(f(*args), ref, rtol=1e-12, atol=1e-12))}


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cc = subprocess.run([os.environ.get("CC", "gcc"), "--version"], capture_output=True,
                        text=True).stdout.splitlines()[0]
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "cc": cc,
            "date": datetime.date.today().isoformat()}


def host_c_bench(params, out: Path, n_calls: int = 200000) -> dict:
    """ns per call of each function, timed inside C with clock_gettime over n_calls calls."""
    c_dir = out / "c"
    write_tree(c_dir, library_files(HOST, params))
    lines = ["#define _POSIX_C_SOURCE 199309L", "#include <stdio.h>", "#include <time.h>", '#include "flyinghand.h"',
             "static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); "
             "return t.tv_sec * 1e9 + t.tv_nsec; }", "volatile double sink;", "int main(void) {", "  int i;"]
    for name in BENCH_FUNCS:
        sf = next(e.function(params) for e in entries("host") if e.name == name)
        vec = representative_vectors(params, sf, 1)[0]
        args = []
        for p in sf.inputs:
            vals = ", ".join(repr(float(x)) for x in np.asarray(vec[p.name], float).reshape(-1))
            if p.size == 1:
                args.append(vals)
            else:
                lines.append(f"  static fh_real {name}_{p.name}[{p.size}] = {{{vals}}};")
                args.append(f"{name}_{p.name}")
        for p in sf.outputs:
            if p.name != "status":
                lines.append(f"  static fh_real {name}_o_{p.name}[{p.size}];")
                args.append(f"{name}_o_{p.name}")
        call = f"{name}({', '.join(args)})"
        first_out = next(p.name for p in sf.outputs if p.name != "status")
        lines += ["  {", "    double t0, best = 1e30; int r;", "    for (r = 0; r < 5; ++r) {", "      t0 = now();",
                  f"      for (i = 0; i < {n_calls}; ++i) {{ sink += {call}; sink += {name}_o_{first_out}[0]; }}",
                  f"      if ((now() - t0) / {n_calls} < best) best = (now() - t0) / {n_calls};", "    }",
                  f'    printf("{name} %.1f\\n", best);', "  }"]
    lines += ["  return 0;", "}"]
    (c_dir / "bench_main.c").write_text("\n".join(lines) + "\n")
    exe = out / "host_bench"
    flags = [f for f in HOST_CFLAGS if f not in ("-pedantic", "-fPIC")]
    subprocess.run([os.environ.get("CC", "gcc"), *flags, "-o", str(exe), *map(str, sorted(c_dir.glob("*.c"))), "-lm"],
                   check=True)
    res = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    return {ln.split()[0]: float(ln.split()[1]) for ln in res.splitlines()}


def python_bench(params) -> dict:
    """µs per call: the CasADi Function from Python, and sympy.lambdify (math module, our intermediates as its CSE)."""
    import sympy as sp

    out = {}
    for name in BENCH_FUNCS:
        sf = next(e.function(params) for e in entries("host") if e.name == name)
        vec = representative_vectors(params, sf, 1)[0]
        args = [np.asarray(vec[p.name], float).reshape(-1) for p in sf.inputs]
        f = to_casadi(sf)
        n = 2000
        t_cas = min(timeit.repeat(lambda: f(*args), number=n, repeat=5)) / n
        t0 = time.perf_counter()
        flat_in = [s for p in sf.inputs for s in p.value]
        flat_out = [p.value[i, j] for p in sf.outputs for j in range(p.value.cols) for i in range(p.value.rows)]
        # the same shared intermediates as the CasADi path, handed to lambdify as its CSE (a plain
        # cse=True over the expanded expressions does not finish in minutes for these functions)
        chain = list(sf.intermediates)
        lam = sp.lambdify(flat_in, flat_out, modules="math", cse=lambda exprs: (chain, list(exprs)))
        t_build = time.perf_counter() - t0
        flat_args = [float(x) for a in args for x in a]
        n2 = 500
        t_lam = min(timeit.repeat(lambda: lam(*flat_args), number=n2, repeat=5)) / n2
        res = f(*args)
        res = res if isinstance(res, (tuple, list)) else [res]
        cas_val = np.concatenate([np.asarray(v).reshape(-1, order="F") for v in res])
        lam_val = np.array([float(v) for v in lam(*flat_args)])
        out[name] = {"casadi_us": t_cas * 1e6, "lambdify_us": t_lam * 1e6, "lambdify_build_s": t_build,
                     "agree": bool(np.allclose(cas_val, lam_val, rtol=1e-9, atol=1e-12)),
                     "ops": op_count(f)}
    return out


def avr_bench(params, out: Path) -> dict:
    """simavr cycles of the Arduino build (polynomial sin/cos, fh_fmul/fh_fma/fh_fadd), of the same kernels with
    avr-libc's float add and multiply, and with libm sin/cos as well."""
    bench = avr.build_bench(params, out / "poly")
    libf = avr.build_bench(params, out / "libfloat", ARDUINO_LIBFLOAT)
    base = avr.build_bench(params, out / "exact", ARDUINO_LIBM)
    flash_poly, flash_exact = avr.function_flash(bench), avr.function_flash(base)
    res = {}
    for sf in bench.fns:
        vecs = representative_vectors(params, sf, 8)
        a = avr.run_vectors(bench, sf.name, vecs)
        b = avr.run_vectors(base, sf.name, vecs)
        c = avr.run_vectors(libf, sf.name, vecs)
        res[sf.name] = {"cycles": max(r.cycles for r in a), "cycles_libm_trig": max(r.cycles for r in b),
                        "cycles_libc_float": max(r.cycles for r in c),
                        "stack_bytes": max(r.stack_bytes for r in a), "flash_bytes": flash_poly[sf.name],
                        "flash_bytes_libm_trig": flash_exact[sf.name],
                        "ops": op_count(kernel_function(sf, ARDUINO))}
    res["_library"] = {"flash_bytes": bench.library.flash_bytes, "sram_bytes": bench.library.sram_bytes,
                       "flash_bytes_libm_trig": base.library.flash_bytes}
    return res


# cycles per call measured in simavr (tests/test_avr.py's firmware, operands of similar size): fh_fadd /
# fh_fmul / fh_fma for add, sub, mul, sq and a product fused into its sum; fh_twice for 2 x; fh_finv for a
# reciprocal and, with fh_fmul, a divide; fh_sincos (the median over the joint domain); fh_fcmp.S's
# maximum, minimum and compares (simavr, operands of either sign); fh_fsqrt (the median over operands of
# every size; avr-libc's sqrt about 490)
COSTS = {"OP_ADD": 114, "OP_SUB": 114, "OP_MUL": 97, "OP_SQ": 97, "OP_TWICE": 41, "OP_DIV": 320, "OP_INV": 223,
         "OP_SQRT": 193, "OP_SIN": 1755, "OP_COS": 1827, "OP_NEG": 20, "OP_FMA": 181, "OP_SINCOS": 626,
         "OP_FMAX": 48, "OP_FMIN": 48, "OP_LT": 52, "OP_LE": 52}
FREE = {"OP_INPUT", "OP_OUTPUT", "OP_CONST", "OP_PARAMETER"}


def op_census(params) -> dict:
    import casadi as ca

    names = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}
    sf = next(e.function(params) for e in entries("arduino") if e.name == "fh_manipulator_control")
    f = kernel_function(sf, ARDUINO)
    out: dict = {}
    for k in range(f.n_instructions()):
        op = names[f.instruction_id(k)]
        if op not in FREE:
            out[op] = out.get(op, 0) + 1
    # the multiplies and adds as the Arduino build runs them: a product read only by one sum is one fh_fma
    from flyinghand_sym.codegen.arduino import arduino_files

    text = next(v for k, v in arduino_files(params).items() if k.endswith("fh_kernels.c"))
    body = text[text.index("/* fhk_manipulator_control:"):]
    body = body[:body.index("\n}\n")]
    if "=fh_sincos(" in body:   # sin and cos of each angle: one fh_sincos (the SX kernel has polynomials)
        out["OP_SINCOS"] = body.count("=fh_sincos(")
    out["OP_FMA"] = body.count("fh_fma(")
    out["OP_MUL"] = body.count("fh_fmul(")
    out["OP_SQ"] = body.count("casadi_sq(")
    out["OP_SUB"] = len(re.findall(r"fh_fadd\(-?a\d+,-a\d+\)", body))
    out["OP_ADD"] = body.count("fh_fadd(") - out["OP_SUB"]
    return out


# the calls of the Arduino kernel's C and the census operation each stands for
_CALLS = {"fh_fma(": "OP_FMA", "fh_fmul(": "OP_MUL", "casadi_sq(": "OP_SQ", "fh_fadd(": "OP_ADD",
          "=fh_sincos(": "OP_SINCOS", "fh_finv(": "OP_INV", "sqrt(": "OP_SQRT", "fh_twice(": "OP_TWICE",
          "casadi_fmax(": "OP_FMAX", "casadi_fmin(": "OP_FMIN", "fh_flt(": "OP_LT", "fh_fle(": "OP_LE",
          "casadi_fabs(": "OP_FABS", "fh_nz(": "OP_IF_ELSE_ZERO"}


def census_split(params) -> dict:
    """The census of ``fh_manipulator_control``'s Arduino C in two parts: the statements that depend on
    the joint angles alone (the kinematic core: FK, the constraint rows, their guards) and the rest
    (what reads the rates, the setpoint, the gains or the base motion), each the sum of its calls
    times COSTS (a truth test at 20, as one of the selects it stands in)."""
    from flyinghand_sym.codegen.arduino import arduino_files

    text = next(v for k, v in arduino_files(params).items() if k.endswith("fh_kernels.c"))
    body = text[text.index("/* fhk_manipulator_control:"):]
    body = body[body.index("static int casadi_f"):body.index("\n}\n")]
    law: dict = {}  # variable -> reads more than the angles
    parts = {"kinematic": 0, "law": 0}
    for ln in body.splitlines():
        m = re.match(r"\s*(a\d+|fh_sc\d+)=(.*);$", ln)
        if not m:
            continue
        expr = m.group(2)
        arg = re.match(r"arg\[(\d+)\]", expr)
        reads = re.findall(r"\b(a\d+|fh_sc\d+)\b", expr)
        law[m.group(1)] = int(arg.group(1)) != 0 if arg else any(law.get(v, False) for v in reads)
        cost = sum(expr.count(call) * (20 if op == "OP_IF_ELSE_ZERO" else COSTS.get(op, 40))
                   for call, op in _CALLS.items())
        parts["law" if law[m.group(1)] else "kinematic"] += cost
    return parts


def census_rows(r: dict) -> str:
    c = r.get("census", {})
    return "\n".join(f"| {op[3:].lower()} | {n} | {COSTS.get(op, 40)} | {n * COSTS.get(op, 40)} |"
                     for op, n in sorted(c.items(), key=lambda kv: -kv[1] * COSTS.get(kv[0], 40)) if n)


def split_text(r: dict) -> str:
    sp, avr = r.get("census_split"), r.get("avr", {})
    g, ctrl = avr.get("fh_gripper_control"), avr.get("fh_manipulator_control")
    g = g.get("cycles") if isinstance(g, dict) else g
    ctrl = ctrl.get("cycles") if isinstance(ctrl, dict) else ctrl
    if not sp or not g or not ctrl:
        return ""
    ratio = ctrl / (sp["kinematic"] + sp["law"])  # the loads, stores, wrapper around the counted calls
    room = (16000 - g) / ratio - sp["law"]
    return (f"Split by what the statements read: the kinematic core, which depends on the joint angles "
            f"alone (the three `fh_sincos`, the FK, the constraint rows, the guards and the joint-stop "
            f"test), comes to {sp['kinematic']:,} cycles by these costs; the rest, which reads the rates, the "
            f"setpoint, the gains or the base motion (the two solves, a_base, f, the clip, the saturation "
            f"flag), to {sp['law']:,}. The function measures {ratio:.2f}x these two together (the loads, "
            f"stores and the wrapper); at that ratio, with the gripper's {g:,} cycles, the pair fits 16,000 "
            f"only if the kinematic core comes down to {room:,.0f} cycles, where its three `fh_sincos` "
            f"alone cost {3 * COSTS['OP_SINCOS']:,}"
            + (": the operations of the rest have to get cheaper too.\n\n" if room < 3 * COSTS["OP_SINCOS"]
               else ".\n\n"))


def census_total(r: dict) -> int:
    return sum(n * COSTS.get(op, 40) for op, n in r.get("census", {}).items())


def generate_bench(repeats: int = 3) -> dict:
    """Cold `flyinghand generate` (an empty cache each time) and the unchanged rerun (the cache filled by
    the cold run), each a fresh process into a fresh output folder."""
    cold, warm = [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            env = dict(os.environ, FLYINGHAND_CACHE=str(Path(tmp) / "cache"))
            for out, folder in ((cold, "gen"), (warm, "gen_rerun")):
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "generate", "--out",
                                str(Path(tmp) / folder)],
                               check=True, capture_output=True, cwd=ROOT, env=env)
                out.append(time.perf_counter() - t0)
    return {"cold_s": cold, "rerun_s": warm}


def startup_bench(repeats: int = 3) -> list[float]:
    """Baseline for the generate time: a fresh process that only imports sympy, casadi and numpy."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import sympy, casadi, numpy"], check=True)
        times.append(time.perf_counter() - t0)
    return times


def sim_section(results: dict) -> str:
    """The mission simulation's section of BENCHMARKS.md."""
    sim = results["sim"]
    c = sim["compiled"]
    rk4 = sim.get("compiled_rk4")
    method = c.get("integrator", "rk4")
    what = ("ros2 (Rosenbrock-W, the grasp's fast velocities implicit; `sim/run.py`)" if method == "ros2"
            else "RK4")
    step_s = c.get("step_s", c.get("rk4_step_s"))
    rows = [f"| compiled, {method} (warm, best of 5; cold incl. build and compile {c['cold_s']:.1f} s) | "
            f"{c['wall_s']:.2f} | "
            f"{c['real_time_factor']:.1f}x |"]
    if rk4:
        rows.append(f"| compiled, explicit RK4 at the step the plant needs ({rk4['steps_per_tick']} steps per tick) "
                    "| "
                    f"{rk4['wall_s']:.2f} | {rk4['real_time_factor']:.1f}x "
                    f"({c['real_time_factor'] / rk4['real_time_factor']:.1f}x slower) |")
    rows += [f"| baseline, free flight 1..2 s | {sim['baseline_free_flight']['wall_s']:.2f} for 1 s | "
             f"{sim['baseline_free_flight']['real_time_factor']:.3f}x |",
             f"| baseline, grasp 8.0..8.2 s | {sim['baseline_grasp']['wall_s']:.2f} for 0.2 s | "
             f"{sim['baseline_grasp']['real_time_factor']:.4f}x |",
             f"| baseline, the mission (projected) | {sim['baseline_projected_wall_s']:.0f} | "
             f"{sim['baseline_projected_real_time_factor']:.3f}x |"]
    agree = ""
    if rk4:
        agree = (f" The RK4 run agrees with it to {rk4['object_position_difference_m'] * 1e3:.2f} mm in the object's "
                 f"position over the whole mission; events (s): {', '.join(f'{t:.3f}' for t in c.get('events_s', []))} "
                 f"against RK4's {', '.join(f'{t:.3f}' for t in rk4['events_s'])}.")
    goal = "met" if c["real_time_factor"] >= 100 else "not met"
    before = sim.get("before") or []
    for k, b in enumerate([before] if isinstance(before, dict) else before):
        rows.insert(1 + k, f"| the same, at commit {b['commit']} (warm, best of {len(b['wall_s'])}, same run) | "
                           f"{min(b['wall_s']):.2f} | {b['real_time_factor']:.1f}x "
                           f"({c['real_time_factor'] / b['real_time_factor']:.2f}x of it) |")
    return f"""The compiled frame function (the coupled plant and the four sampled controllers, CasADi C compiled with
the host compiler, cached by content hash, called through ctypes) integrated with {what} at
{step_s * 1e6:.1f} us, {c['steps_per_tick']} steps per 2 ms tick, against the same plant (`sim.plant.assemble` on
NumPy, the subsystem models through `sympy.lambdify`) integrated by `scipy.integrate.solve_ivp` (RK45,
rtol 1e-6, atol 1e-9) tick by tick under the same inputs (the compiled run's zero-order-hold log). The
baseline ran a free-flight window and a grasp window of the same run (it agrees with the compiled run
at their ends to {max(sim['baseline_free_flight']['uav_position_difference_m'], sim['baseline_grasp']['object_position_difference_m']):.1e} m); its
whole-mission time is projected from them by the {sim['contact_time_s']:.1f} s the mission spends in contact.{agree}

| | wall time (s) | real-time factor |
|---|---|---|
""" + "\n".join(rows) + f"""

The compiled simulation is **{sim['ratio']:.0f}x** faster than the baseline. The issue's goal of 100x
faster than real time is **{goal}** ({c['real_time_factor']:.1f}x).{_friction_note(sim)}{_commits_note(before)}
"""


def _friction_note(sim: dict) -> str:
    if "friction_fastest_mode_rad_s" not in sim:
        return ""
    return (f" At the closed grasp the plant's fastest mode is {sim['fastest_mode_rad_s']:,.0f} rad/s and the "
            f"friction states' fastest {sim['friction_fastest_mode_rad_s']:,.0f} rad/s (`summary.json`); the object "
            f"slipped {sim['slip_in_hand_max_mm']:.3f} mm in the hand.")


def main() -> None:
    params = load_params()
    results = {"machine": machine()}
    with tempfile.TemporaryDirectory() as tmp:
        print("host C ...", flush=True)
        results["host_c_ns"] = host_c_bench(params, Path(tmp) / "host")
        print("python (CasADi Function, sympy.lambdify, hand-written NumPy) ...", flush=True)
        results["python"] = python_bench(params)
        results["numpy"] = numpy_bench(params)
        results["host_c_ns_measured"] = machine()
        if not avr.missing_tools():
            print("AVR (simavr) ...", flush=True)
            results["avr"] = avr_bench(params, Path(tmp) / "avr")
            results["avr_measured"] = machine()
            print("AVR: the fixed-point probe ...", flush=True)
            results["fixed_point"] = fixed_point.probe(params, Path(tmp) / "fixed")
            results["fixed_point_measured"] = machine()
    print("cold flyinghand generate ...", flush=True)
    results["generate_s"] = generate_bench()
    results["startup_s"] = startup_bench()
    results["generate_s_measured"] = machine()
    results["census"] = op_census(params)
    results["census_split"] = census_split(params)
    print("mission simulation against solve_ivp + sympy.lambdify (about 15 s) ...", flush=True)
    from sim_baseline import sim_bench
    results["sim"] = sim_bench(params)
    results["sim_measured"] = machine()
    if not avr.missing_tools(sketch=True):
        print("flight firmware in simavr (about 10 minutes) ...", flush=True)
        from firmware import firmware_bench
        results["firmware"] = firmware_bench(params)
        results["firmware_measured"] = machine()
        # the functions' cycles the section quotes beside the firmware's, as generated/ held them in this run
        results["firmware_functions"] = json.loads((ROOT / "generated" / "MANIFEST.json").read_text())["arduino"][
            "functions"]
        print("the mission with the firmware in the loop (about 5 minutes) ...", flush=True)
        from pil import pil_bench
        results["pil"] = pil_bench(params)
        results["pil_measured"] = machine()
    print(f"{CAMPAIGN_WHAT} ...", flush=True)
    from campaign import campaign_bench, keep_history
    before = _previous()
    results["campaign"] = campaign_bench(params)
    results["campaign_measured"] = machine()
    results["campaign_history"] = keep_history(before, results["campaign"], results["campaign_measured"])
    print("MuJoCo side by side (about 3 minutes) ...", flush=True)
    from mujoco_check import mujoco_bench
    results["mujoco"] = mujoco_bench(params)
    results["mujoco_measured"] = machine()
    print("synthesis: flyinghand tune beside flyinghand verify on five plants (about 6 minutes) ...", flush=True)
    import tune
    results["tune"] = {name: tune.bench_plant(text, 3) for name, text in tune.PLANTS.items()}
    results["tune_runs"] = 3
    results["tune_measured"] = machine()
    print("vehicles: the '+', the X, the hexarotor, the tilted one and the four-finger hand (about 6 minutes) ...",
          flush=True)
    from vehicles import vehicles_bench
    results["vehicles"] = vehicles_bench(params)
    results["vehicles_measured"] = machine()
    print("peers: SymForce, sympy.printing.c, plain CasADi (a few minutes: SymForce's codegen) ...", flush=True)
    import peers
    with tempfile.TemporaryDirectory() as tmp:
        results["peers"] = {"host": peers.host_bench(params, Path(tmp) / "host"),
                            "avr": peers.avr_bench(params, Path(tmp) / "avr") if not avr.missing_tools() else {}}
    results["peers_measured"] = machine()
    write_atomic(ROOT / "benchmarks" / "results.json", json.dumps(results, indent=2, sort_keys=True) + "\n")
    write_atomic(ROOT / "BENCHMARKS.md", render(results))
    print((ROOT / "BENCHMARKS.md").read_text())


def _ad_host(v: dict, ours: float) -> str:
    if "casadi_ad_ns" not in v:
        return "-"
    return f"{v['casadi_ad_ops']} / {v['casadi_ad_ns']:.1f} ({v['casadi_ad_ns'] / ours:.2f}x)"


def peer_rows(r: dict) -> tuple[str, str, str, str, str, str]:
    host, avr_p = r["peers"]["host"], r["peers"]["avr"]
    rows = []
    for name, v in host.items():
        ours = v["ours_ns"]
        sfv = v["symforce"]
        sym = (f"{sfv['ops']} / {v['symforce_ns']:.1f} ({v['symforce_ns'] / ours:.2f}x); rel. diff "
               f"{v['symforce_rel_diff']:.1e}"
               if "symforce_ns" in v else sfv.get("error", "-"))
        kern = f"{v['ours_kernel_ns']:.1f}" if "ours_kernel_ns" in v else "-"
        rows.append(f"| `{name}` | {r['python'][name]['ops'] if name in r['python'] else '-'} / {ours:.1f} | {kern} | "
                    f"{v['sympy_ops']} / {v['sympy_ns']:.1f} ({v['sympy_ns'] / ours:.2f}x) | "
                    f"{v['plain_casadi_ops']} / {v['plain_casadi_ns']:.1f} ({v['plain_casadi_ns'] / ours:.2f}x) | "
                    f"{_ad_host(v, ours)} | {sym} |")
    arows, ratios = [], []
    for name, v in avr_p.items():
        ours = r.get("avr", {}).get(name)
        lib_sram = r["avr"]["_library"]["sram_bytes"]
        oc = f"{ours['cycles']} / {ours['flash_bytes']} / {lib_sram} (the whole library)" if ours else "not on the Arduino"
        cells = []
        for kind in ("sympy", "plain_casadi", "casadi_ad"):
            k = v.get(kind, {})
            if "cycles" in k and k["cycles"]:
                ratio = f" ({k['cycles'] / ours['cycles']:.2f}x)" if ours else ""
                if ours and kind != "casadi_ad":  # the same expressions: the span of the AVR sentence
                    ratios.append(k["cycles"] / ours["cycles"])
                cells.append(f"{k['cycles']}{ratio} / {k['flash_bytes']} / {k['sram_bytes']}")
            else:
                cells.append(k.get("error", "-"))
        arows.append(f"| `{name}` | {oc} | {cells[0]} | {cells[1]} | {cells[2]} |")
    span = f"{min(ratios):.1f} to {max(ratios):.1f}x" if ratios else "-"
    kr = [v["ours_kernel_ns"] / min(v[k] for k in ("sympy_ns", "plain_casadi_ns", "symforce_ns") if k in v)
          for v in host.values() if "ours_kernel_ns" in v]
    api = [v["ours_ns"] - v["ours_kernel_ns"] for v in host.values() if "ours_kernel_ns" in v]
    kern_span = f"{min(kr):.2f} to {max(kr):.2f}x" if kr else "-"
    # the two timings are separate measurements: a difference within the noise shows as 0, not below it
    api_span = f"{max(min(api), 0.0):.0f} to {max(api):.0f}" if api else "-"
    ad = []
    for name, v in host.items():
        if "casadi_ad_ops" in v and name in r["python"]:
            c = avr_p.get(name, {}).get("casadi_ad", {}).get("cycles")
            ours_c = r.get("avr", {}).get(name, {}).get("cycles")
            avr_txt = f", {c / ours_c:.1f}x the AVR cycles" if c and ours_c else ""
            ad.append(f"`{name}` {v['casadi_ad_ops'] / r['python'][name]['ops']:.1f}x the operations{avr_txt}")
    ad_note = "; ".join(ad) if ad else "-"
    return "\n".join(rows), "\n".join(arows), span, kern_span, api_span, ad_note


def render(r: dict) -> str:
    m = r["machine"]
    peer_host, peer_avr, avr_span, kern_span, api_span, ad_note = peer_rows(r)
    rows = []
    for name in BENCH_FUNCS:
        ns = r["host_c_ns"][name]
        py = r["python"][name]
        rows.append(f"| `{name}` | {py['ops']} | {ns:.0f} | {py['casadi_us'] * 1e3:.0f} "
                    f"({py['casadi_us'] * 1e3 / ns:.0f}x) | "
                    f"{py['lambdify_us'] * 1e3:.0f} ({py['lambdify_us'] * 1e3 / ns:.0f}x) | "
                    f"{py['lambdify_build_s']:.2f} |")
    avr_rows = []
    a = r.get("avr", {})
    for name, v in a.items():
        if name.startswith("_"):
            continue
        lf = v.get("cycles_libc_float")
        lf = f"{lf} ({v['cycles'] / lf:.2f}x)" if lf else "-"
        avr_rows.append(f"| `{name}` | {v['ops']} | {v['cycles']} ({v['cycles'] / 16:.0f} us) | {lf} | "
                        f"{v['cycles_libm_trig']} "
                        f"({v['cycles'] / v['cycles_libm_trig']:.2f}x) | {v['flash_bytes']} | "
                        f"{v['flash_bytes_libm_trig']} | "
                        f"{v['stack_bytes']} |")
    lib = a.get("_library", {})
    ctrl = a.get("fh_manipulator_control", {})
    budget = load_params().firmware.cpu_frequency / 500.0     # cycles: a 500 Hz loop's period
    gen, start = statistics.median(r["generate_s"]["cold_s"]), statistics.median(r["startup_s"])
    rerun = statistics.median(r["generate_s"]["rerun_s"])
    verdict = "met" if ctrl and ctrl["cycles"] <= budget else "NOT met"
    pair = ctrl.get("cycles", 0) + a.get("fh_gripper_control", {}).get("cycles", 0)
    return with_section_dates(r, f"""# Benchmarks

Machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, {m['cc']}; run on {m['date']} with
`python benchmarks/run.py` (raw numbers in `benchmarks/results.json`). {_one_run(r)} Every figure is
measured in the same run as its baseline; the machine is shared, so read the ratios.

## Host: ns per call (double)

Generated C timed in C (`clock_gettime`, best of 5 x 200,000 calls, `-O2`), against the CasADi Function
of the same catalogue entry called from Python and `sympy.lambdify` (math module) of the same
expressions with the same shared intermediates given as its CSE, on the same inputs. Ratios are against the generated C.

| function | SX ops | generated C (ns) | CasADi Function from Python (ns) | sympy.lambdify (ns) | lambdify build (s) |
|---|---|---|---|---|---|
{chr(10).join(rows)}

`fh_quad_dynamics` against a hand-written NumPy implementation of the same model (1) (in
`benchmarks/run.py`; it agrees with the generated code to 1e-12: {r['numpy']['agree']}):
{r['numpy']['fh_quad_dynamics_us'] * 1e3:.0f} ns per call from Python, {r['numpy']['fh_quad_dynamics_us'] * 1e3 / r['host_c_ns']['fh_quad_dynamics']:.0f}x the generated C.

## AVR: the Arduino build on the ATmega2560 (simavr, 16 MHz)

Cycles per call (the worst of 8 representative inputs) of the float library: sin and cos of each joint
angle by `fh_sincos.S` (the polynomials in 24-bit fixed point, the upper arm length folded in; proven
error bound, see the header) and the float multiply, fused multiply-add and add of `fh_fmul.S` /
`fh_fadd.S` (truncating: < 5 ulp and < 2^-21 |a b| + 2 ulp; the add faithful, < 1 ulp; tested in simavr against the
exact results over the whole float range and every special value; a product read only by one sum is fused), the reciprocal of `fh_finv.S` (< 3 ulp) for the
reciprocals and divides, the maximum, minimum and compares of `fh_fcmp.S` (a NaN operand gives NaN;
exact) and the square root of `fh_fsqrt.S` (< 2.3 ulp, bounded on every mantissa), against the same kernels with the polynomials as avr-libc float operations,
and with avr-libc's `sin`/`cos` as well.

| function | SX ops | cycles (us) | with avr-libc float ops (ratio) | with avr-libc float ops and sin/cos (ratio) | flash (B) | flash with libm trig (B) | peak stack (B) |
|---|---|---|---|---|---|---|---|
{chr(10).join(avr_rows)}

Library: {lib.get('flash_bytes', '-')} B flash (budget {AVR_BUDGET['library_flash_bytes']}), {lib.get('sram_bytes', '-')} B static SRAM
(budget {AVR_BUDGET['library_sram_bytes']}). `fh_manipulator_control` budget: {budget} cycles (a 500 Hz loop):
**{verdict}** ({ctrl.get('cycles', '-')} cycles).
The manipulator and gripper control steps together: **{pair} cycles** ({pair / 16:.0f} us); the goal
for a 1 kHz loop, 16,000 cycles: **{"met" if pair <= 16000 else "NOT met"}**.

## Pipeline

Cold `flyinghand generate` (a fresh process and an empty cache: the whole catalogue, host and Arduino C,
the AVR build and the simavr runs for the manifest): median {gen:.2f} s of {len(r['generate_s']['cold_s'])}
(goal: under 10 s); the unchanged rerun (a fresh process, the content-hash cache filled by the cold run,
the tree written into an empty folder): median {rerun:.2f} s (goal: under 1 s; {gen / rerun:.0f}x faster
than cold). The baseline, a fresh process that only imports sympy, casadi and numpy: {start:.2f} s (the
cold run is {gen / start:.1f}x it; the rerun needs none of them).

## Where the AVR cycles go (`fh_manipulator_control`, Arduino build)

The kernel's operations by type as the Arduino build runs them (the multiplies and adds counted in its
C: a product read only by one sum is one `fh_fma`; the rest from the SX kernel), times the measured
ATmega2560 costs per call (simavr, operands of similar size): `fh_fadd` 114, `fh_fmul` 97 and `fh_fma`
181 cycles (avr-libc: 145 and 155, 300 for the pair), `fh_sincos` 626 (the median over the joint domain;
the polynomials as float operations cost about 1,750 per angle), `fh_twice` 41 and `fh_finv` 223 (a
divide is `fh_finv` and `fh_fmul`: 320; avr-libc's divide 505), `fh_fsqrt` 193 (avr-libc's sqrt 489),
`fh_fmax`/`fh_fmin` 48 and the compares `fh_flt`/`fh_fle` 52 (avr-libc's C99
fmax 45 to 51, which would clip a NaN away; a compare through `__ltsf2` 69); selects, fabs and the logic
counted at 40. Against the simavr
measurement (the difference is the loads and stores around each call and the API wrapper):

| operation | count | cycles each | cycles |
|---|---|---|---|
{census_rows(r)}
| **estimate** | | | **{census_total(r)}** (measured {ctrl.get('cycles', '-')}) |

{split_text(r)}What is left after the trigonometry is float arithmetic the model needs: the forward kinematics
(the sphere intersection: about 50 operations, a reciprocal, a square root and a divide), the
Jacobian's constraint terms and its two solves through one adjugate (about 60), the moving-base terms
of eta_man and the impedance law (about 35). Each float operation pays the unpacking, the special
cases, the alignment and the packing again, and the loads and stores around its call: about 150 cycles
on average here. On `fh_manipulator_control`, from the table above: avr-libc float operations with libm
sin/cos {ctrl.get('cycles_libm_trig', '-')} cycles, with the polynomials {ctrl.get('cycles_libc_float', '-')}, this library
{ctrl.get('cycles', '-')} (the steps between, in earlier runs: the truncating multiply and add about 31,300, the fused
multiply-adds 29,800, `fh_sincos` with the arm length folded in 26,500, no null tests of the kernel's
argument pointers 26,300, `fh_finv`, `fh_twice` and truth tests on the float's bits 25,300). The
16,000-cycle goal for both steps would need the arithmetic itself to change; the next section measures
what integer arithmetic would buy.

{fixed_point.section(r)}## Peers: what a user would otherwise pick, for the same functions

The same SymPy expressions (our model, our intermediates) through SymForce 0.12 (C++ with Eigen, its
SymEngine API; the chain substituted forward so that SymForce sees the shared subexpressions, Piecewise
as its branchless selects; generation about 1.3 s per function), `sympy.printing.c` (our intermediates as C statements) and plain CasADi code generation (its
defaults: no CSE, libm sin/cos, `casadi_int` long long). And what a CasADi user writes for the Jacobian:
the same closed-form FK in SX with J = `ca.jacobian(p, theta)` by automatic differentiation (for the
impedance law the same law on that J; its status has no singularity test), generated with the same
defaults. Host: SX or SymPy op count / ns per call, all
timed in one C++ executable at -O2 with the same inputs (ratio against ours; each peer's first output
agrees with ours to the relative difference shown for SymForce, to 1e-15 for the others).

| function | ours: ops / ns | our kernel alone: ns | sympy.printing.c: ops / ns | plain CasADi: ops / ns | CasADi, J by AD: ops / ns | SymForce: ops / ns |
|---|---|---|---|---|---|---|
{peer_host}

AVR (ATmega2560, float, simavr): cycles per call (ratio against ours) / flash (B) / static SRAM (B) of the
function; ours is the Arduino library (fixed-point sin/cos with a proven bound, status checks and
output zeroing included).

| function | ours | sympy.printing.c | plain CasADi | CasADi, J by AD |
|---|---|---|---|---|
{peer_avr}

Reading: the gains are in the formulation (FK by elimination, the Jacobian through the FK's 2x2 system,
the rotation of q / |q| without a square root), which the peers here share because they print our
expressions. Where a user would differentiate the FK instead (CasADi's AD, the same answer to 1e-15)
the cost is {ad_note}. On the host our kernel alone runs at {kern_span} the time of the fastest peer: the same
arithmetic, so the same speed within the machine's noise. The public API costs {api_span} ns more per call:
it checks every input and output for finiteness, returns a status and zeroes the outputs on failure, and its
kernels sit behind the wrappers in their own translation unit. SymForce's C++ is the fastest for the
quadrotor dynamics (its CSE over the whole substituted expression finds more sharing than our chain). Its outputs differ from ours by up to
1.6e-7 relative (its `sign`-based branchless selects and its epsilon). On the AVR ours is {avr_span}
faster than the same expressions printed by the peers: `fh_sincos`, `fh_finv` and the library's own float
multiply, fused multiply-add and add (the peers use avr-libc's float operations and libm's sin/cos).

## Mission simulation (`flyinghand simulate`, the default 20 s mission)

{sim_section(r)}
{_tune(r)}{_vehicles(r)}{_firmware(r)}{_pil(r)}{_campaign(r)}{_mujoco(r)}{fuzz_pointer()}""")


def _vehicles(r: dict) -> str:
    """The vehicles' section, when measured (``--vehicles``)."""
    if "vehicles" not in r:
        return ""
    from vehicles import vehicles_section  # benchmarks/vehicles.py

    return vehicles_section(r["vehicles"]) + "\n"


def _firmware(r: dict) -> str:
    """The flight firmware's section, when measured (``--firmware``)."""
    if "firmware" not in r:
        return ""
    from firmware import firmware_section  # benchmarks/firmware.py

    fns = r.get("firmware_functions") or json.loads((ROOT / "generated" / "MANIFEST.json").read_text())["arduino"][
        "functions"]
    return firmware_section(r["firmware"], fns)


def _pil(r: dict) -> str:
    """The section of the mission with the firmware in the loop, when measured (``--pil``)."""
    if "pil" not in r:
        return ""
    from pil import pil_section  # benchmarks/pil.py

    return pil_section(r["pil"])


def _campaign(r: dict) -> str:
    """The campaigns' section, when measured (``--campaign``)."""
    if "campaign" not in r:
        return ""
    from campaign import campaign_section  # benchmarks/campaign.py

    return campaign_section(r["campaign"], r.get("campaign_history", []))


def _mujoco(r: dict) -> str:
    """The MuJoCo cross-check's section, when measured (``--mujoco``)."""
    if "mujoco" not in r:
        return ""
    from mujoco_check import mujoco_section  # benchmarks/mujoco_check.py

    return mujoco_section(r["mujoco"])


def fuzz_pointer() -> str:
    """Where the extreme-value sweep is recorded: its own file (it takes hours, so it is not part of this run)."""
    f = ROOT / "benchmarks" / "fuzz_results.json"
    if not f.exists():
        return ""
    doc = json.loads(f.read_text())
    return ("\n## Extreme values: every scalar parameter at 1e-6x and 1e6x through the commands\n\n"
            "Not part of this run: the sweep takes hours on this machine. `python benchmarks/fuzz_params.py` "
            f"records it in `benchmarks/FUZZ.md` with its own date and machine (its last run: {doc['date']}, "
            f"{doc['runs']} runs, {doc['failures']} failures).\n")


def _tune(r: dict) -> str:
    """The synthesis section (``benchmarks/tune.py``'s plants), when measured."""
    if "tune" not in r:
        return ""
    from tune import section  # benchmarks/tune.py

    meta = r["tune_measured"]
    return section(r["tune"], {"date": meta["date"], "machine": meta["cpu"], "cores": meta["cores"],
                               "python": meta["python"], "runs": r.get("tune_runs", 3)}) + "\n"


# each section's heading and the results key whose measurement it shows
SECTION_KEYS = (("Host:", "host_c_ns"), ("AVR:", "avr"), ("Pipeline", "generate_s"), ("Where the AVR", "avr"),
                ("Fixed point", "fixed_point"), ("Peers", "peers"), ("Mission simulation", "sim"),
                ("Synthesis", "tune"), ("Vehicles", "vehicles"), ("Flight firmware", "firmware"), ("The mission with the firmware", "pil"),
                ("Campaigns", "campaign"), ("The flying hand in MuJoCo", "mujoco"))


def _measured(r: dict, key: str) -> dict:
    return r.get(f"{key}_measured") or r["machine"]


def _one_run(r: dict) -> str:
    when = {(_measured(r, k)["date"], _measured(r, k)["cpu"]) for _, k in SECTION_KEYS if k in r}
    if len(when) == 1:
        return "Every section below was measured in this one run, on this machine."
    return ("Sections were measured on different days or machines (each says which): "
            + "; ".join(f"{d} on {c}" for d, c in sorted(when)) + ".")


def with_section_dates(r: dict, text: str) -> str:
    """``text`` with, under each section's heading, the date and the machine it was measured on.

    Parameters
    ----------
    r : dict
        The results (``<key>_measured`` for each section re-measured alone; ``machine`` for the whole run).
    text : str
        BENCHMARKS.md without those lines.

    Returns
    -------
    str
        The document.
    """
    out = []
    for line in text.splitlines():
        out.append(line)
        if line.startswith("## "):
            key = next((k for head, k in SECTION_KEYS if line[3:].startswith(head)), None)
            if key is not None:
                m = _measured(r, key)
                out += ["", f"*Measured on {m['date']} on {m['cpu']} ({m['cores']} cores, Python {m['python']}).*"]
    return "\n".join(out) + ("\n" if text.endswith("\n") else "")


def _commits_note(before) -> str:
    """A sentence on the rows timed at earlier commits (their ratio is the code's, not the machine's)."""
    if not before:
        return ""
    return (" The rows at earlier commits are this repository's mission at those commits, timed in the same run on"
            " the same machine: their ratios compare the code, free of the machine's load.")


def sim_only(against: tuple = ()) -> None:
    """Re-measure the mission simulation's section only (``--sim [--against REF[,REF...]]``), keeping the other
    sections' results, and re-render BENCHMARKS.md."""
    from sim_baseline import sim_bench

    f = ROOT / "benchmarks" / "results.json"
    results = json.loads(f.read_text())
    print("mission simulation against solve_ivp + sympy.lambdify"
          + (f" and the warm runs at {', '.join(against)}" if against else "") + " ...", flush=True)
    results["sim"] = sim_bench(load_params(), against)
    results["sim_measured"] = machine()
    f.write_text(json.dumps(results, indent=2, sort_keys=True) + "\n")
    (ROOT / "BENCHMARKS.md").write_text(render(results))


def _previous() -> dict:
    """The results file as it stands (empty when there is none or it cannot be read)."""
    try:
        return json.loads((ROOT / "benchmarks" / "results.json").read_text())
    except (OSError, ValueError):
        return {}


def section_only(key: str, what: str, bench) -> None:
    """Re-measure one section only (``results[key] = bench(params)``, with the machine and date), keeping the
    other sections' results, and re-render BENCHMARKS.md."""
    f = ROOT / "benchmarks" / "results.json"
    results = json.loads(f.read_text())
    print(f"{what} ...", flush=True)
    before = dict(results)
    results[key] = bench(load_params())
    results[f"{key}_measured"] = machine()
    if key == "firmware":
        results["firmware_functions"] = json.loads((ROOT / "generated" / "MANIFEST.json").read_text())["arduino"][
            "functions"]
    if key == "campaign":
        from campaign import keep_history
        results["campaign_history"] = keep_history(before, results[key], results[f"{key}_measured"])
    f.write_text(json.dumps(results, indent=2, sort_keys=True) + "\n")
    (ROOT / "BENCHMARKS.md").write_text(render(results))


CAMPAIGN_WHAT = ("campaign throughput: a serial loop, two plain processes and a local Dask cluster, interleaved "
                 "(about 12 minutes)")
USAGE = ("usage: python benchmarks/run.py [--render | --sim [--against REF[,REF...]] | --firmware | --pil | "
         "--campaign | --mujoco | --vehicles]  "
         "(no option: every section, about 45 minutes)")


def check_arguments(argv: list) -> None:
    """One line and exit 2 for an option this script does not know, before anything is measured (an unknown
    one once ran every section).

    Parameters
    ----------
    argv : list of str
        The arguments after the script's name.
    """
    known = {"--render", "--sim", "--against", "--firmware", "--pil", "--campaign", "--mujoco", "--vehicles"}
    args = list(argv)
    if "--against" in args:
        i = args.index("--against")
        if i + 1 >= len(args) or args[i + 1].startswith("--") or "--sim" not in args:
            print(f"benchmarks/run.py: --against needs --sim and a list of references\n{USAGE}", file=sys.stderr)
            sys.exit(2)
        del args[i + 1]
    bad = [a for a in args if a not in known]
    if bad:
        print(f"benchmarks/run.py: unknown option {bad[0]!r}\n{USAGE}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    check_arguments(sys.argv[1:])
    if "--pil" in sys.argv:
        from pil import pil_bench
        section_only("pil", "the mission with the firmware in the loop (about 5 minutes)", pil_bench)
        sys.exit(0)
    if "--campaign" in sys.argv:
        from campaign import campaign_bench
        section_only("campaign", CAMPAIGN_WHAT, campaign_bench)
        sys.exit(0)
    if "--vehicles" in sys.argv:
        from vehicles import vehicles_bench
        section_only("vehicles", "vehicles: the '+', the X, the hexarotor, the tilted one and the four-finger hand "
                     "(about 6 minutes)", vehicles_bench)
        sys.exit(0)
    if "--mujoco" in sys.argv:
        from mujoco_check import mujoco_bench
        section_only("mujoco", "MuJoCo side by side (about 3 minutes)", mujoco_bench)
        sys.exit(0)
    if "--firmware" in sys.argv:
        from firmware import firmware_bench
        section_only("firmware", "flight firmware in simavr (about 20 minutes)", firmware_bench)
        sys.exit(0)
    if "--sim" in sys.argv:
        i = sys.argv.index("--against") if "--against" in sys.argv else None
        sim_only(tuple(sys.argv[i + 1].split(",")) if i is not None else ())
        sys.exit(0)
    if "--render" in sys.argv:  # BENCHMARKS.md again from benchmarks/results.json, nothing measured
        (ROOT / "BENCHMARKS.md").write_text(render(json.loads((ROOT / "benchmarks" / "results.json").read_text())))
        sys.exit(0)
    if shutil.which("gcc") is None:
        sys.exit("benchmarks need a C compiler: apt-get install -y gcc")
    if not Path("/usr/include/eigen3/Eigen/Dense").exists():   # the peers' section, measured last
        sys.exit("benchmarks need Eigen for the SymForce peer: apt-get install -y libeigen3-dev")
    main()
