"""Generated C against the SymPy model, the no-NaN contract, and generate/--check determinism."""

import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, assert_rel, poisoned_inputs
from sympy_eval import sympy_evaluate

from flyinghand_sym.codegen.catalogue import entries
from flyinghand_sym.codegen.generate import representative_vectors
from flyinghand_sym.codegen.target import ARDUINO, ARDUINO_LIBFLOAT, HOST
from flyinghand_sym.models import delta as dm
from flyinghand_sym.numeric.bridge import evaluate
from flyinghand_sym.testing.c_interp import EXACT_OPS, interpret
from flyinghand_sym.testing.host import HostLibrary, build_host_library


@pytest.fixture(scope="module")
def host(tmp_path_factory, host_cc):
    so = build_host_library(ROOT / "generated" / "c", tmp_path_factory.mktemp("host"))
    return HostLibrary(so)


def _random_inputs(params, sf, rng, n):
    vecs = representative_vectors(params, sf, n)
    for v in vecs:  # perturb every input away from the representative point
        for k in v:
            if k in ("dtheta", "a_m", "omega_m", "domega_m", "f_ext", "M_ext", "ddp_e_m", "dp_e_m", "tau"):
                v[k] = rng.normal(0, 1.0, np.size(v[k]))
    return vecs


@pytest.mark.slow
@pytest.mark.parametrize("name", [e.name for e in entries("host")])
def test_host_c_matches_sympy(params, host, rng, name):
    e = next(e for e in entries("host") if e.name == name)
    sf = e.function(params)
    n_ok = 0
    for v in _random_inputs(params, sf, rng, 12):
        full = dict(v)
        for p in sf.inputs:  # inputs a function needs beyond the representative ones
            full.setdefault(p.name, rng.normal(0, 0.5, p.size))
        ref = sympy_evaluate(sf, **full)
        st, out = host.call(sf, **full)
        if sf.has_status:
            assert st == int(ref["status"][0])
        if st != 0:
            continue
        n_ok += 1
        for p in sf.outputs:
            if p.name != "status":
                assert_rel(out[p.name], ref[p.name], 1e-12, f"{name}.{p.name}")
    assert n_ok >= 6


def test_unreachable_returns_nonzero_and_zeroed_outputs(params, host):
    ik = dm.delta_ik(params.manipulator)
    st, out = host.call(ik, p_e_m=[0, 0, 0.5])
    assert st == 1 and np.all(out["theta"] == 0)
    st, out = host.call(ik, p_e_m=[np.nan, 0, 0.1])
    assert st != 0 and np.all(np.isfinite(out["theta"])) and np.all(out["theta"] == 0)
    jac = dm.delta_jacobian(params.manipulator)
    st, out = host.call(jac, theta=[np.inf, 0, 0])
    assert st != 0 and np.all(out["J"] == 0)


@pytest.mark.parametrize("name", [e.name for e in entries("host")])
def test_a_non_finite_input_gives_status_100_and_zero_outputs(params, host, rng, name):
    """Every element of every input, set to NaN or +-inf: status FH_ERR_NONFINITE and all outputs 0,
    also where the value would have been clipped, selected away or not read at all."""
    sf = next(e for e in entries("host") if e.name == name).function(params)
    for what, v in poisoned_inputs(params, sf, rng):
        st, out = host.call(sf, **v)
        assert st == 100, f"{name} with {what}: status {st}"
        assert all(np.all(y == 0) for y in out.values()), f"{name} with {what}: outputs not zeroed"


def test_casadi_path_matches_sympy_path(params, rng):
    """The bridge (SymPy -> CasADi) against SymPy's own printer, for every catalogue function."""
    for e in entries():
        sf = e.function(params)
        for v in _random_inputs(params, sf, rng, 3):
            for p in sf.inputs:
                v.setdefault(p.name, rng.normal(0, 0.5, p.size))
            a, b = evaluate(sf, **v), sympy_evaluate(sf, **v)
            for p in sf.outputs:
                assert_rel(a[p.name], b[p.name], 1e-12, f"{e.name}.{p.name}", scale=1e-12)


@pytest.mark.slow
def test_generate_is_deterministic_and_check_detects_drift(tmp_path):
    gen = tmp_path / "gen"
    cmd = [sys.executable, "-m", "flyinghand_sym.cli", "generate", "--out", str(gen)]
    subprocess.run(cmd, check=True, capture_output=True)
    first = {p.relative_to(gen): p.read_bytes() for p in gen.rglob("*") if p.is_file()}
    subprocess.run(cmd, check=True, capture_output=True)
    second = {p.relative_to(gen): p.read_bytes() for p in gen.rglob("*") if p.is_file()}
    assert first == second
    # the committed tree is what the code generates
    root = ROOT / "generated"
    committed = {p.relative_to(root): p.read_bytes() for p in root.rglob("*") if p.is_file()}
    assert committed == first, "generated/ is stale: run `flyinghand generate`"
    ok = subprocess.run(cmd + ["--check"], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    # edit one file, add one: --check names both and exits 1
    k = gen / "c" / "fh_kernels.c"
    k.write_text(k.read_text().replace("a1", "a2", 1))
    (gen / "c" / "stray.c").write_text("int x;\n")
    bad = subprocess.run(cmd + ["--check"], capture_output=True, text=True)
    assert bad.returncode == 1
    assert "c/fh_kernels.c (2 lines differ)" in bad.stderr and "c/stray.c" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 2  # progress line + the one error line


def test_changed_parameters_change_the_code(tmp_path, params):
    from flyinghand_sym.codegen.c_export import library_files
    from flyinghand_sym.params import load_params

    p2 = tmp_path / "p.toml"
    p2.write_text("[manipulator]\nforearm = 0.16\n")
    a = library_files(HOST, params)["fh_kernels.c"]
    b = library_files(HOST, load_params(p2))["fh_kernels.c"]
    assert a != b


def test_every_file_is_stamped():
    for p in (ROOT / "generated").rglob("*"):
        if p.is_file():
            head = p.read_text()[:300]
            assert "Do not edit" in head or "do not edit" in head, p


def _same_results(before: str, after: str, ops: dict, rng) -> None:
    """Two versions of a kernel, interpreted in double on 20 random inputs of [-1, 1]: the same outputs."""
    import re

    n_in = max(int(i) for i in re.findall(r"arg\[(\d+)\]\[", before)) + 1
    for _ in range(20):
        args = [rng.uniform(-1.0, 1.0, 12) for _ in range(n_in)]
        want, got = interpret(before, args, ops), interpret(after, args, ops)
        assert want.keys() == got.keys() and want
        for key in want:
            assert got[key] == pytest.approx(want[key], rel=1e-9, abs=1e-12), (key, before[:60])


def test_fused_multiply_add_keeps_every_kernel_result(params, rng):
    """The Arduino kernels before and after ``fuse_multiply_add``, run statement by statement in double
    (fh_fma(x, y, z) = x y + z, every operation exact) on random inputs: the same outputs to rounding
    (the pass moves each product to its one sum and deletes it; a wrong liveness call would change them);
    and it fuses most of the products."""
    import re

    from flyinghand_sym.codegen.c_export import kernels_source
    from flyinghand_sym.codegen.c_passes import fast_float_ops, fuse_multiply_add

    fns = [e.function(params) for e in entries("arduino")]
    plain = fast_float_ops(kernels_source(fns, ARDUINO_LIBFLOAT), fuse=False)
    fused = fuse_multiply_add(plain)
    ops = EXACT_OPS
    kern = re.compile(r"static int casadi_f\d+\(.*?\n}\n", re.S)
    pairs = list(zip(kern.findall(plain), kern.findall(fused)))
    assert len(pairs) == len(fns) and fused.count("fh_fma(") > 150
    for before, after in pairs:
        assert before != after
        _same_results(before, after, ops, rng)


def test_merged_selects_keep_every_kernel_result(params, rng):
    """``merge_selects`` turns CasADi's if_else (two selects and an add) into one select: the Arduino
    kernels before and after it, interpreted in double on random inputs, give the same outputs (a wrong
    liveness or value call would change them; the guarded reciprocals and the status codes go through
    it), and it merges at least the reciprocal guards and status codes of the manipulator kernels."""
    import re

    from flyinghand_sym.codegen.c_export import kernels_source
    from flyinghand_sym.codegen.c_passes import fast_float_ops, merge_selects

    fns = [e.function(params) for e in entries("arduino")]
    plain = fast_float_ops(kernels_source(fns, ARDUINO_LIBFLOAT), fuse=False, merge=False)
    merged = merge_selects(plain)
    kern = re.compile(r"static int casadi_f\d+\(.*?\n}\n", re.S)
    pairs = list(zip(kern.findall(plain), kern.findall(merged)))
    assert len(pairs) == len(fns)
    n = len(re.findall(r"=\(fh_nz\(a\d+\)\?a\d+:a\d+\);", merged))
    assert n >= 10 and plain.count("fh_fadd(") - merged.count("fh_fadd(") == n
    assert not re.search(r"=\(fh_nz\(a\d+\)\?a\d+:a\d+\);", plain)
    ops = {**EXACT_OPS, "sin": np.sin, "cos": np.cos}
    for before, after in pairs:
        _same_results(before, after, ops, rng)


def test_sincos_routing_keeps_every_kernel_result(params, rng):
    """The Arduino kernels with sin/cos of the joint angles routed through fh_sincos (its polynomials,
    scaled by the folded factor, evaluated in double) against the kernels with the same polynomials as SX
    operations, statement by statement in double on random angles of the domain: the same outputs; one
    fh_sincos per angle and no libm sin/cos of an angle left; the functions without angles untouched."""
    import re

    from flyinghand_sym.codegen.c_export import (
        angle_half_width,
        fixed_trig,
        kernels_source,
    )
    from flyinghand_sym.numeric.approx import sincos_poly

    fns = [e.function(params) for e in entries("arduino")]
    poly = sincos_poly(angle_half_width(fns))
    _, L = fixed_trig(fns, ARDUINO)  # fh_sincos returns L sin and L cos
    ops = {**EXACT_OPS, "fh_sin": lambda x: L * poly.sin(x), "fh_cos": lambda x: L * poly.cos(x)}
    kern = re.compile(r"/\* (fhk_\w+):\(.*?\nstatic int casadi_f\d+\(.*?\n}\n", re.S)
    poly_k = {m.group(1): m.group(0) for m in kern.finditer(kernels_source(fns, ARDUINO_LIBFLOAT))}
    routed = {m.group(1): m.group(0) for m in kern.finditer(kernels_source(fns, ARDUINO))}
    assert poly_k.keys() == routed.keys() == {"fhk_" + sf.name[3:] for sf in fns}
    for sf in fns:
        name = "fhk_" + sf.name[3:]
        before, after = poly_k[name], routed[name]
        if sf.angle_domain is None:
            assert "fh_sincos" not in after
            continue
        assert after.count("=fh_sincos(") == 3 and not re.search(r"\b(sin|cos)\(", after)
        _same_results(before, after, ops, rng)


@pytest.mark.parametrize("half_width", [0.4, 1.0, 1.6708, 1.99, 2.5])
def test_fixed_sincos_model_is_within_its_proven_bound(half_width):
    """FixedSinCos.model (bit for bit the AVR routine, tests/test_avr.py) on every 2e-6 rad of [-h, h]
    against double sin/cos: within the proven bounds, and those bounds are not loose by more than 10x."""
    from flyinghand_sym.codegen.fixed_trig import fixed_sincos

    f = fixed_sincos(half_width)
    x = np.linspace(-half_width, half_width, int(half_width / 1e-6)).astype(np.float32)
    s, c = f.model(x)
    es, ec = np.max(np.abs(s - np.sin(x.astype(float)))), np.max(np.abs(c - np.cos(x.astype(float))))
    assert es <= f.sin_bound and ec <= f.cos_bound
    assert es > f.sin_bound / 10 and ec > f.cos_bound / 10


def test_fixed_sincos_rejects_a_range_its_scheme_cannot_hold(params, monkeypatch):
    """fixed_sincos refuses a joint range its Q1.23 scheme cannot hold; the Arduino library then keeps
    the polynomials as float operations instead of failing. By default the routine folds in the upper
    arm length, the one factor of every sin and cos of the angles."""
    from flyinghand_sym.codegen import c_export
    from flyinghand_sym.codegen.fixed_trig import fixed_sincos

    with pytest.raises(ValueError, match="too wide for the fixed-point routine"):
        fixed_sincos(3.2)
    with pytest.raises(ValueError, match="scale -0.1 outside"):
        fixed_sincos(1.0, -0.1)
    fns = [e.function(params) for e in entries("arduino")]
    h, L = c_export.fixed_trig(fns, ARDUINO)
    assert L == params.manipulator.upper_arm and h == c_export.angle_half_width(fns)
    assert c_export.fixed_trig(fns, ARDUINO_LIBFLOAT) is None and c_export.fixed_trig(fns, HOST) is None
    monkeypatch.setattr(c_export, "angle_half_width", lambda fns: 3.2)
    assert c_export.fixed_trig(fns, ARDUINO) is None
    files = c_export.library_files(ARDUINO, params)
    assert c_export.SINCOS_FILE not in files and "fh_sincos" not in files["fh_kernels.c"]
    assert files["fh_kernels.c"].count("fh_fma(") > 150


def test_sincos_routing_refuses_a_trig_it_cannot_route(params):
    """In a kernel with joint angles an SX sin/cos stands for L sin/L cos: one the pass cannot route (here
    of a value that is not an angle input) would be computed wrongly by libm, so the pass stops with the
    statement."""
    from flyinghand_sym.codegen.c_passes import route_sincos

    sf = next(e.function(params) for e in entries("arduino") if e.name == "fh_delta_fk")
    text = ("/* fhk_delta_fk:(theta[3])->(p_e_m[3],status) */\n"
            "static int casadi_f0(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem) "
            "{\n"
            "  casadi_real a0, a1, a2;\n  a0=arg[0][0];\n  a1=sin(a0);\n  a2=(a0+a1);\n  a2=cos(a2);\n"
            "  res[0][0]=a2;\n  return 0;\n}\n")
    with pytest.raises(RuntimeError, match=r"not routed: a2=cos\(a2\);"):
        route_sincos(text, [sf])
    ok = route_sincos(text.replace("a2=cos(a2);", "a2=cos(a0);"), [sf])
    assert ok.count("fh_sincos(a0)") == 1 and "a1=fh_sc0.s;" in ok and "a2=fh_sc0.c;" in ok


def test_status_codes_are_one_enum_each_and_the_header_defines_them():
    import re

    from flyinghand_sym.models import delta as dm
    from flyinghand_sym.numeric.bridge import evaluate
    from flyinghand_sym.params import load_params
    from flyinghand_sym.status import FAMILIES, IkStatus, KinStatus

    header = (ROOT / "generated" / "c" / "flyinghand.h").read_text()
    defined = {m.group(1): int(m.group(2)) for m in re.finditer(r"#define (FH_\w+) (\d+)\n", header)}
    for prefix, family in FAMILIES.items():
        for m in family:
            name = f"FH_{prefix}{m.name}"
            if m.value:
                assert defined.pop(name) == m.value, name
    assert defined == {"FH_OK": 0}, f"defines no enum writes: {defined}"
    # the models emit their family's members: an unreachable point, a point beyond a stop, no assembly
    d = load_params(None).manipulator
    ik, fk = dm.delta_ik(d), dm.delta_fk(d)
    assert IkStatus(int(evaluate(ik, p_e_m=[0.0, 0.0, 5.0])["status"][0])) is IkStatus.UNREACHABLE
    assert KinStatus(int(evaluate(fk, theta=[0.0, 0.0, 3.0])["status"][0])) is KinStatus.NO_ASSEMBLY


def test_a_target_is_one_of_the_builds_that_exist():
    """``Target``: the shipped builds and the baselines carry the C type and header of their platform, and a
    combination no build has (the AVR routines on the host, fixed point without them, an unknown platform)
    is refused when it is made, not deep in code generation."""
    from flyinghand_sym.codegen.target import ARDUINO_LIBM, Target

    assert (HOST.real, HOST.header, ARDUINO.real, ARDUINO.header) == ("double", "flyinghand.h", "float",
                                                                      "FlyingHand.h")
    assert ARDUINO.fixed_point and ARDUINO_LIBFLOAT.approx_trig and not ARDUINO_LIBFLOAT.fast_float
    assert not (ARDUINO_LIBM.approx_trig or ARDUINO_LIBM.fast_float)
    for bad, match in ((dict(platform="host", fast_float=True, approx_trig=True), "host build"),
                       (dict(platform="arduino", fixed_point=True, approx_trig=True), "fast_float"),
                       (dict(platform="arduino", fast_float=True), "approx_trig"),
                       (dict(platform="esp32"), "must be one of")):
        with pytest.raises(ValueError, match=match):
            Target(**bad)


def test_the_manifest_holds_the_flight_firmwares_worst_tick_against_its_budget(params):
    """generate measures the flight firmware's whole tick in simavr under the ground station's traffic (the
    link's bytes, the ADC sweep, both laws; ``codegen.fit.firmware_tick``): one tick a period over the
    stream, the worst within requirements.max_tick_share of the period at firmware.loop_rate, and the
    notebooks' AVR budget shows that figure, not a function the firmware does not run."""
    import json

    from flyinghand_sym import tuning
    from flyinghand_sym.codegen.fit import TICK_STREAM_S, avr_budget

    a = json.loads((ROOT / "generated" / "MANIFEST.json").read_text())["arduino"]
    t, period = a["flight_firmware_tick"], params.firmware.cpu_frequency / params.firmware.loop_rate
    assert t["period_cycles"] == period and a["budget"] == avr_budget(params)
    assert a["budget"]["flight_firmware_tick_cycles"] == params.requirements.max_tick_share * period
    assert abs(t["ticks"] - TICK_STREAM_S * params.firmware.loop_rate) <= 2
    assert 0 < t["median_cycles"] <= t["worst_cycles"] <= params.requirements.max_tick_share * period
    assert a["within_budget"]["flight_firmware_tick_cycles"] is True
    b = tuning.avr_budget(params, "manipulator", ROOT / "generated" / "MANIFEST.json")
    assert b["function"] == "fh_manipulator_impedance" and b["background"] == "fh_manipulator_kinematics"
    assert b["tick"]["worst_cycles"] == t["worst_cycles"]
