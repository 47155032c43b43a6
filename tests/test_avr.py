"""The real AVR toolchain: -Werror builds, the float C in simavr against the double model, the
example sketch on the real Arduino core, and the manifest's figures re-measured."""

import json

import numpy as np
import pytest
from conftest import ROOT, poisoned_inputs

from flyinghand_sym.codegen import avr
from flyinghand_sym.codegen.arduino import arduino_files
from flyinghand_sym.codegen.generate import avr_figures, representative_vectors
from flyinghand_sym.codegen.target import ARDUINO
from flyinghand_sym.fileio import write_tree
from flyinghand_sym.numeric.bridge import evaluate

pytestmark = pytest.mark.avr


@pytest.fixture(scope="module")
def bench(tmp_path_factory, params, avr_tools):
    return avr.build_bench(params, tmp_path_factory.mktemp("avr"))


def _vectors(params, sf, rng, n):
    vecs = representative_vectors(params, sf, n)
    for v in vecs:
        for k in ("dtheta", "a_m", "omega_m", "domega_m"):
            if k in v:
                v[k] = rng.normal(0, 1.0, 3)
    return vecs


@pytest.mark.parametrize("name", ["fh_delta_ik", "fh_delta_fk", "fh_delta_jacobian", "fh_manipulator_control",
                                  "fh_manipulator_kinematics", "fh_manipulator_impedance",
                                  "fh_gripper_control"])
def test_float_c_in_simavr_matches_the_double_model(params, bench, rng, name):
    sf = next(f for f in bench.fns if f.name == name)
    vecs = _vectors(params, sf, rng, 16)
    results = avr.run_vectors(bench, name, vecs)
    worst = 0.0
    for v, r in zip(vecs, results):
        ref = evaluate(sf, **avr.float32_inputs(sf, v))
        assert r.status == (int(ref["status"][0]) if "status" in ref else 0)
        for p in sf.outputs:
            if p.name == "status":
                continue
            e, a = ref[p.name], r.outputs[p.name]
            err = float(np.max(np.abs(a - e)) / max(np.max(np.abs(e)), 1e-30))
            worst = max(worst, err)
            assert err <= 1e-4, f"{name}.{p.name}: relative error {err:.2e}"
        assert r.cycles > 100 and r.stack_bytes > 0
    print(f"{name}: worst relative error {worst:.2e} over {len(vecs)} vectors")


def test_avr_status_paths_zero_the_outputs(bench):
    (r,) = avr.run_vectors(bench, "fh_delta_ik", [{"p_e_m": np.array([0.0, 0.0, 0.5])}])
    assert r.status == 1 and np.all(r.outputs["theta"] == 0)
    (r,) = avr.run_vectors(bench, "fh_delta_fk", [{"theta": np.array([np.nan, 0.0, 0.0])}])
    assert r.status != 0 and np.all(r.outputs["p_e_m"] == 0)


@pytest.mark.parametrize("name", ["fh_delta_ik", "fh_delta_fk", "fh_delta_jacobian", "fh_manipulator_control",
                                  "fh_manipulator_kinematics", "fh_manipulator_impedance",
                                  "fh_gripper_control"])
def test_avr_non_finite_input_gives_status_100_and_zero_outputs(params, bench, rng, name):
    """On the ATmega2560: every element of every input set to NaN or +-inf gives status 100 and zeroed
    outputs (fh_finite of the inputs; NaN-propagating fh_fmax/fh_fmin behind it)."""
    sf = next(f for f in bench.fns if f.name == name)
    cases = list(poisoned_inputs(params, sf, rng))
    for (what, _), r in zip(cases, avr.run_vectors(bench, name, [v for _, v in cases])):
        assert r.status == 100 and all(np.all(y == 0) for y in r.outputs.values()), (name, what, r.status)


def test_library_builds_with_werror_and_fits(bench):
    assert bench.library.sram_bytes <= 1024
    assert bench.library.flash_bytes <= 32 * 1024
    flash, sram = avr.firmware_size(bench.elf)
    # the float runtime and the bench are linked in (the link's fh_link.o, which the bench does not call,
    # is dropped by --gc-sections)
    used = sum(avr.object_size(o)[0] for o in bench.library.objects if o.stem != "fh_link")
    assert flash > used


def test_a_warning_fails_the_library_build(tmp_path, params, avr_tools):
    lib = tmp_path / "FlyingHand"
    files = arduino_files(params)
    files["src/fh_api.c"] += "\nstatic int unused_helper(void) { return 1; }\n"
    write_tree(lib, files)
    with pytest.raises(avr.ToolchainError, match="unused_helper"):
        avr.build_library(lib, tmp_path / "obj")


@pytest.mark.slow
def test_manifest_figures_are_current(params, tmp_path, avr_tools):
    committed = json.loads((ROOT / "generated" / "MANIFEST.json").read_text())["arduino"]
    assert committed == json.loads(json.dumps(avr_figures(params, tmp_path)))
    assert set(committed["functions"]) == {"fh_delta_ik", "fh_delta_fk", "fh_delta_jacobian", "fh_manipulator_control",
                                           "fh_manipulator_kinematics", "fh_manipulator_impedance",
                                           "fh_gripper_control"}


@pytest.mark.slow
@pytest.mark.arduino
def test_example_sketch_builds_on_the_arduino_core_and_runs(params, tmp_path, arduino_core):
    lib = tmp_path / "FlyingHand"
    write_tree(lib, arduino_files(params))
    elf = avr.build_sketch(lib, tmp_path / "sketch")
    flash, sram = avr.firmware_size(elf)
    assert flash < 64 * 1024 and sram < 4096
    harness = avr.build_harness(tmp_path / "h")
    # potentiometers at mid scale: all three joints at the middle of their stops
    out = avr.run_sketch(elf, harness, 1.1, {0: 2500, 1: 2500, 2: 2500})
    lines = [ln for ln in out.splitlines() if ln.startswith("loops ")]
    assert lines, out
    fields = lines[-1].split()
    kv = dict(zip(fields[0::2], fields[1::2]))
    assert kv["status"] == "0"
    d = params.manipulator
    # 2500 mV at the 5 V reference: count floor(1024 * 2500 / 5000) = 512, read at its centre
    th = d.theta_min + (d.theta_max - d.theta_min) * (512 + 0.5) / 1024
    from flyinghand_sym.workspace import Delta

    p = Delta(d).fk([th] * 3)
    mm = [float(x) for x in fields[fields.index("p_mm") + 1:]]
    np.testing.assert_allclose(mm, 1000 * p, atol=0.02)


def test_joint_angles_near_the_smallest_normal_are_status_0_as_on_the_host(params, bench, rng):
    """A joint angle of 1.5e-38 rad (between 2^-126 and 2^-124, where fh_sincos's L sin once left the float
    range) gives the double model's status 0 and outputs on the AVR, in every function that takes sin
    and cos of the joint angles."""
    for name in ("fh_delta_fk", "fh_delta_jacobian", "fh_manipulator_control"):
        sf = next(f for f in bench.fns if f.name == name)
        vecs = _vectors(params, sf, rng, 3)
        for v, theta in zip(vecs, ([1.5e-38, 0.35, 0.2], [0.3, -4.6e-38, 2.0 ** -126], [-1.2e-38, 3e-38, 0.1])):
            v["theta"] = np.array(theta)
        for v, r in zip(vecs, avr.run_vectors(bench, name, vecs)):
            ref = evaluate(sf, **avr.float32_inputs(sf, v))
            ref_status = int(ref["status"][0]) if "status" in ref else 0
            assert r.status == 0 == ref_status, f"{name} {v['theta']}: {r.status}"
            for p in sf.outputs:
                if p.name != "status":
                    e = ref[p.name]
                    assert np.max(np.abs(r.outputs[p.name] - e)) <= 1e-4 * max(np.max(np.abs(e)), 1e-30), p.name


def test_angles_beyond_the_domain_report_status_3(params, bench):
    _, lo, hi = __import__("flyinghand_sym.models.delta", fromlist=["x"]).angle_domain(params.manipulator)
    (r,) = avr.run_vectors(bench, "fh_delta_fk", [{"theta": np.array([hi + 0.01, 0.2, 0.2])}])
    assert r.status == 3 and np.all(r.outputs["p_e_m"] == 0)


@pytest.mark.slow
@pytest.mark.arduino
def test_gripper_sketch_builds_and_holds_its_setpoint(params, tmp_path, arduino_core):
    lib = tmp_path / "FlyingHand"
    write_tree(lib, arduino_files(params))
    elf = avr.build_sketch(lib, tmp_path / "sketch", "GripperImpedance")
    out = avr.run_sketch(elf, avr.build_harness(tmp_path / "h"), 0.6, {3: 2000})
    line = [ln for ln in out.splitlines() if ln.startswith("loops ")][-1].split()
    kv = dict(zip(line[0::2], line[1::2]))
    s = params.gripper.motor_pulley * 6.2831853 * (409 + 0.5) / 1024  # 2000 mV at 5 V: count 409, its centre
    assert kv["status"] == "0" and float(kv["s_mm"]) == pytest.approx(1000 * s, abs=0.02)
    assert float(kv["s_ref_mm"]) == pytest.approx(float(kv["s_mm"]), abs=0.02)
    assert abs(float(kv["tau_mNm"])) < 0.05  # at its setpoint and at rest: no torque


_FAST_OPS_FW = r"""
#include <avr/io.h>
#include <avr/interrupt.h>
#include <avr/sleep.h>
#include <stdint.h>
float fh_fmul(float a, float b);
float fh_fadd(float a, float b);
float fh_fma(float a, float b, float c);
float fh_finv(float x);
float fh_twice(float x);
float fh_fmax(float x, float y);
float fh_fmin(float x, float y);
float fh_flt(float x, float y);
float fh_fle(float x, float y);
unsigned char fh_finite(const float *x, unsigned char n);
float fh_fsqrt(float x);
@FLOAT_IO@
int main(void) {
  for (;;) {
    uint8_t id = GPIOR2;
    float a, b, c, r, v[3];
    if (id == 0xFF) break;
    a = rdf(); b = rdf(); c = rdf();
    v[0] = a; v[1] = b; v[2] = c;
    GPIOR0 = 1;
    switch (id) {
    case 1: r = fh_fmul(a, b); break;
    case 2: r = fh_fadd(a, b); break;
    case 3: r = fh_fma(a, b, c); break;
    case 4: r = fh_finv(a); break;
    case 5: r = fh_twice(a); break;
    case 6: r = fh_fmax(a, b); break;
    case 7: r = fh_fmin(a, b); break;
    case 8: r = fh_flt(a, b); break;
    case 9: r = fh_fle(a, b); break;
    case 10: r = fh_finite(v, 3); break;
    default: r = fh_fsqrt(a); break;
    }
    GPIOR0 = 2;
    wrf(r);
  }
  cli(); sleep_enable(); sleep_cpu();
  return 0;
}
"""


def _run_fast_ops(tmp_path, op: int, a: np.ndarray, b: np.ndarray, c: np.ndarray | None = None,
                  raw: bool = False) -> np.ndarray:
    """The results of fast-float operation ``op`` in simavr: doubles, or with ``raw`` the float32 words
    as they came (a NaN's payload kept)."""
    from flyinghand_sym.codegen.c_export import fast_float_sources

    srcs = []
    for name, text in fast_float_sources().items():
        (tmp_path / name).write_text(text)
        if name.endswith(".S"):
            srcs.append(str(tmp_path / name))
    (tmp_path / "fw.c").write_text(_FAST_OPS_FW.replace("@FLOAT_IO@", avr.FLOAT_IO_C))
    elf = tmp_path / "fw.elf"
    avr.run_tool(["avr-gcc", *avr.CFLAGS, "-std=c99", *avr.WARN, "-o", str(elf), str(tmp_path / "fw.c"), *srcs],
             "fast float ops firmware")
    stream = bytearray()
    c = np.zeros_like(a) if c is None else c
    words = np.stack([np.asarray(v, np.float32).view(np.uint32) for v in (a, b, c)], axis=1)
    for row in words:
        stream.append(op)
        stream += row.astype("<u4").tobytes()
    stream.append(0xFF)
    bench = avr.Bench(elf, avr.build_harness(tmp_path), [], None)
    calls = avr.run_stream(bench, bytes(stream))
    out = np.frombuffer(b"".join(data for _, _, data in calls), "<u4").view(np.float32)
    return out.copy() if raw else out.astype(float)


def _operands(rng, n):
    a = (rng.normal(0, 1, n) * 10.0 ** rng.uniform(-8, 8, n)).astype(np.float32)
    b = (rng.normal(0, 1, n) * 10.0 ** rng.uniform(-8, 8, n)).astype(np.float32)
    return a, b


TINY, HUGE = 2.0 ** -126, 2.0 ** 128          # the smallest normal float and the overflow threshold
MAXF = float(np.finfo(np.float32).max)
SPECIALS = np.concatenate([np.float32([0.0, -0.0, np.inf, -np.inf, np.nan, 1.0, -1.0, 1.5, MAXF, -MAXF, TINY, -TINY,
                                       2.0 ** -125, 1e-45, -1e-45, 1.1754942e-38, -1.1754942e-38, 3.0, 2.0 ** 127]),
                           np.array([0x7FC00001, 0xFF800001, 0x7FFFFFFF], np.uint32).view(np.float32)])


def _whole_range(rng, n):
    """n floats of uniformly random bits: every exponent (subnormals, inf and NaN included) and sign."""
    return rng.integers(0, 2 ** 32, n, dtype=np.uint64).astype(np.uint32).view(np.float32)


def _pairs_at_the_ends(rng, n):
    """Pairs whose exact product falls within a few ulp of 2^-126 or of 2^128, on either side."""
    a = (rng.uniform(1, 2, n) * 2.0 ** rng.integers(-60, 60, n) * rng.choice([-1, 1], n)).astype(np.float32)
    target = np.where(rng.random(n) < 0.5, TINY, HUGE) * (1 + rng.uniform(-3e-7, 3e-7, n))
    with np.errstate(over="ignore"):
        b = (target / np.abs(a.astype(float)) * rng.choice([-1, 1], n)).astype(np.float32)
    return a, b


def _all_pairs(rng, n):
    """Random whole-range pairs, pairs at the range ends, and every special value with every other and
    with random operands, in both places."""
    a, b = _whole_range(rng, n), _whole_range(rng, n)
    ea, eb = _pairs_at_the_ends(rng, n // 2)
    sa, sb = np.meshgrid(SPECIALS, SPECIALS)
    r = _whole_range(rng, SPECIALS.size * 8)
    sx = np.repeat(SPECIALS, 8)
    return (np.concatenate([a, ea, sa.ravel(), sx, r]), np.concatenate([b, eb, sb.ravel(), r, sx]))


def _ulp(x):
    """The unit in the last place of a float32 in the binade of |x| (x double, nonzero, normal range)."""
    return np.ldexp(1.0, np.frexp(np.abs(x))[1] - 24)


def _bits(x):
    return np.asarray(x, np.float32).view(np.uint32)


def _check(ok, what, a, b, got, c=None):
    if not np.all(ok):
        i = np.flatnonzero(~ok)[:4]
        extra = f", c = {c[i]!r}" if c is not None else ""
        raise AssertionError(f"{what}: {int(np.sum(~ok))} cases off their promise, e.g. a = {a[i]!r}, b = {b[i]!r}"
                             f"{extra} -> {got[i]!r}")


def test_fast_multiply_keeps_its_header_over_the_whole_float_range(tmp_path, rng, avr_tools):
    """fh_fmul(a, b) against the exact product (exact in double) over every exponent, both signs of zero,
    subnormals, inf and NaN in both operands and products within a few ulp of 2^-126 and 2^128: within 5
    ulp between 2^-126 and the largest float; +-0 below 2^-126 (or, within 2^-21 above it, either); +-inf
    from 2^128 (or, within 2^-21 above it, a float within 5 ulp); NaN for an infinite or NaN factor; the sign
    the product's, as fh_fmul.S's header promises."""
    a, b = _all_pairs(rng, 6000)
    got = _run_fast_ops(tmp_path, 1, a, b, raw=True)
    ea, eb = (_bits(a) >> 23) & 0xFF, (_bits(b) >> 23) & 0xFF
    special = (ea == 0xFF) | (eb == 0xFF)
    zero = ~special & ((ea == 0) | (eb == 0))
    with np.errstate(invalid="ignore"):
        P = np.where(special | zero, 0.0, a.astype(float) * b.astype(float))
    sign_ok = np.signbit(got) == (np.signbit(a) ^ np.signbit(b))
    mag, g = np.abs(P), np.abs(got.astype(float))
    with np.errstate(invalid="ignore", over="ignore"):
        within = np.abs(got.astype(float) - P) < 5 * _ulp(np.where(mag > 0, mag, 1.0))
    ok = np.where(special, np.isnan(got),
         np.where(zero | (mag < TINY), (g == 0) & sign_ok,
         np.where(mag < TINY * (1 + 2 ** -21), ((g == 0) | within) & sign_ok,
         np.where(mag < HUGE, within & sign_ok,
         np.where(mag < HUGE * (1 + 2 ** -21), ((g == np.inf) | within) & sign_ok, (g == np.inf) & sign_ok)))))
    _check(ok, "fh_fmul", a, b, got)
    assert (mag < TINY * (1 + 2 ** -21)).sum() > 200 and (mag > MAXF).sum() > 200   # the ends were reached


def _exact_sum(a, b):
    from fractions import Fraction

    return [Fraction(float(x)) + Fraction(float(y)) for x, y in zip(a, b)]


def test_fast_add_keeps_its_header_over_the_whole_float_range(tmp_path, rng, avr_tools):
    """fh_fadd(a, b) against the exact sum (fractions) over the whole float range, near cancellations and
    every special value in either operand: faithful (the exact sum when it is a float, else one of its
    two neighbours); subnormals count as zeros of their sign (-0 only from two negative zeros); a result
    below 2^-126 or an exact cancellation +0; +-inf from 2^128 (within 2^-31 above it, the largest float
    too); inf - inf NaN; an infinite or NaN operand otherwise returned bit for bit."""
    a, b = _all_pairs(rng, 4000)
    m = 1500  # near cancellation: b = -a (1 + eps)
    a2 = (rng.normal(0, 1, m) * 10.0 ** rng.uniform(-30, 30, m)).astype(np.float32)
    b2 = (-a2 * (1 + rng.normal(0, 1e-4, m))).astype(np.float32)
    a, b = np.concatenate([a, a2, np.float32([MAXF, 2 ** 127])]), np.concatenate([b, b2, np.float32([MAXF, 2 ** 104])])
    got = _run_fast_ops(tmp_path, 2, a, b, raw=True)
    ea, eb = (_bits(a) >> 23) & 0xFF, (_bits(b) >> 23) & 0xFF
    ok = np.zeros(a.size, bool)
    for i in range(a.size):
        x, y, r = a[i], b[i], got[i]
        if ea[i] == 0xFF or eb[i] == 0xFF:
            if np.isnan(x) or np.isnan(y) or (np.isinf(x) and np.isinf(y) and np.signbit(x) != np.signbit(y)):
                ok[i] = np.isnan(r)
            else:
                ok[i] = _bits(r) == _bits(x if np.isinf(x) else y)
        elif ea[i] == 0 and eb[i] == 0:
            ok[i] = _bits(r) == (0x80000000 if np.signbit(x) and np.signbit(y) else 0)
        elif ea[i] == 0 or eb[i] == 0:
            ok[i] = _bits(r) == _bits(y if ea[i] == 0 else x)
        else:
            (S,) = _exact_sum([x], [y])
            mag = abs(S)
            if S == 0 or mag < TINY:
                ok[i] = _bits(r) == 0
            elif mag >= HUGE:
                ok[i] = (abs(float(r)) == np.inf or (mag < HUGE * (1 + 2 ** -31) and abs(float(r)) == MAXF)) \
                    and np.signbit(r) == (S < 0)
            else:
                near = float(S)
                err = abs(S - type(S)(float(r))) if np.isfinite(r) else mag
                exact_float = type(S)(float(np.float32(near))) == S
                ok[i] = (err == 0) if exact_float else (err < float(_ulp(near)))
    _check(ok, "fh_fadd", a, b, got)


def test_fused_multiply_add_keeps_its_header_over_the_whole_float_range(tmp_path, rng, avr_tools):
    """fh_fma(a, b, c) against the exact a b + c (fractions): within 2^-21 |a b| + 2 ulp between 2^-126 and
    the largest float; c bit for bit when a b is below 2^-126 (or within 2^-21 above it) or c is infinite
    or NaN, also when a b overflows, except inf - inf, NaN; +-inf when a b or the sum reach 2^128 (within
    the bound above it, the largest float too); NaN for an infinite or NaN factor. Triples over the whole
    range, near cancellations, c of the product's size, products at the ends, special values in every
    operand."""
    from fractions import Fraction

    n = 3000
    a, b = _all_pairs(rng, n)
    k = a.size
    with np.errstate(invalid="ignore"):
        ab = a.astype(float) * b.astype(float)
    c = _whole_range(rng, k)
    with np.errstate(over="ignore", invalid="ignore"):
        sel = rng.random(k) < 0.5
        m = sel.sum()
        c[sel] = (-ab[sel] * (1 + rng.normal(0, 1e-4, m)) * 10.0 ** rng.uniform(-1.5, 1.5, m)).astype(np.float32)
    cs = np.tile(SPECIALS, k // SPECIALS.size + 1)[:k]
    a, b, c = np.concatenate([a, a]), np.concatenate([b, b]), np.concatenate([c, cs])
    got = _run_fast_ops(tmp_path, 3, a, b, c, raw=True)
    ea, eb, ec = ((_bits(v) >> 23) & 0xFF for v in (a, b, c))
    ok = np.zeros(a.size, bool)
    for i in range(a.size):
        x, y, z, r = a[i], b[i], c[i], got[i]
        if ea[i] == 0xFF or eb[i] == 0xFF:
            ok[i] = np.isnan(r)
            continue
        P = 0.0 if ea[i] == 0 or eb[i] == 0 else float(x) * float(y)
        same_c = _bits(r) == _bits(z)
        if abs(P) < TINY:
            ok[i] = same_c
            continue
        if ec[i] == 0xFF:
            inf_minus_inf = np.isinf(z) and abs(P) >= HUGE and (P < 0) != np.signbit(z)
            ok[i] = np.isnan(r) if inf_minus_inf else same_c
            if abs(P) >= HUGE and abs(P) < HUGE * (1 + 2 ** -21):
                ok[i] = ok[i] or same_c
            continue
        if abs(P) >= HUGE * (1 + 2 ** -21):
            ok[i] = abs(float(r)) == np.inf and np.signbit(r) == (P < 0)
            continue
        E = Fraction(P) + (Fraction(float(z)) if ec[i] else 0)
        bound = Fraction(abs(P)) * Fraction(2) ** -21 + 2 * Fraction(float(_ulp(max(float(abs(E)), TINY))))
        within = np.isfinite(r) and abs(Fraction(float(r)) - E) <= bound
        if abs(P) < TINY * (1 + 2 ** -21) and same_c:
            ok[i] = True
        elif abs(E) >= HUGE:
            ok[i] = (abs(float(r)) == np.inf and np.signbit(r) == (E < 0)) or within
        elif abs(E) < TINY:
            ok[i] = _bits(r) == 0 or within
        else:
            ok[i] = within or (abs(P) >= HUGE and abs(float(r)) == np.inf)
    _check(ok, "fh_fma", a, b, got, c)


_SINCOS_FW = r"""
#include <avr/io.h>
#include <avr/interrupt.h>
#include <avr/sleep.h>
#include <stdint.h>
typedef struct { float s, c; } fh_sincos_t;
fh_sincos_t fh_sincos(float x);
@FLOAT_IO@
int main(void) {
  for (;;) {
    uint8_t id = GPIOR2;
    float x; fh_sincos_t r;
    if (id == 0xFF) break;
    x = rdf();
    GPIOR0 = 1; r = fh_sincos(x); GPIOR0 = 2;
    wrf(r.s); wrf(r.c);
  }
  cli(); sleep_enable(); sleep_cpu();
  return 0;
}
"""


def _run_sincos(tmp_path, half_width: float, scale: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from flyinghand_sym.codegen.c_export import fast_float_sources, sincos_source

    (tmp_path / "fh_sincos.S").write_text(sincos_source(half_width, scale))
    (tmp_path / "fh_mul24.inc").write_text(fast_float_sources()["fh_mul24.inc"])
    (tmp_path / "fw.c").write_text(_SINCOS_FW.replace("@FLOAT_IO@", avr.FLOAT_IO_C))
    elf = tmp_path / "fw.elf"
    avr.run_tool(["avr-gcc", *avr.CFLAGS, "-std=c99", *avr.WARN, "-o", str(elf), str(tmp_path / "fw.c"),
              str(tmp_path / "fh_sincos.S")], "fh_sincos firmware")
    stream = bytearray()
    for v in x.astype(np.float32):
        stream.append(1)
        stream += np.float32(v).tobytes()
    stream.append(0xFF)
    calls = avr.run_stream(avr.Bench(elf, avr.build_harness(tmp_path), [], None), bytes(stream))
    out = np.frombuffer(b"".join(raw for _, _, raw in calls), "<f4").reshape(-1, 2)
    return out[:, 0], out[:, 1]


@pytest.mark.parametrize("half_width,scale", [(None, None), (1.0, 1.0), (2.5, 3.0)])
def test_fixed_sincos_in_simavr_is_its_model_bit_for_bit_and_within_its_bound(tmp_path, rng, params, avr_tools,
                                                                              half_width, scale):
    """fh_sincos.S in simavr on 2,700 seeded angles of [-h, h] (500 of them tiny, down to the smallest normal
    2^-126, where the exponent of L sin x leaves the normal range), the stops and cos's zero:
    bit for bit FixedSinCos.model, and L sin, L cos within the proven bounds (double). The library's routine
    (the parameters' joint domain, L the upper arm), and two others that exercise the last step's shift
    (h = 1, L = 1) and u = x^2/16 with L > 1 (h = 2.5, L = 3); zero, subnormal, infinite and NaN angles."""
    from flyinghand_sym.codegen.c_export import fixed_trig
    from flyinghand_sym.codegen.catalogue import entries
    from flyinghand_sym.codegen.fixed_trig import fixed_sincos

    if half_width is None:
        half_width, scale = fixed_trig([e.function(params) for e in entries("arduino")], ARDUINO)
    f = fixed_sincos(half_width, scale)
    h = f.half_width
    tiny = np.float32([2.0 ** -126, 1.5e-38, 3e-38, 4.69e-38, 2.0 ** -124, 2.0 ** -123, 2.0 ** -120, 1e-30, 1e-20])
    x = np.concatenate([rng.uniform(-h, h, 2200), rng.choice([-1, 1], 300) * 10.0 ** rng.uniform(-12, -1, 300),
                        rng.choice([-1, 1], 200) * 10.0 ** rng.uniform(-37.93, -12, 200), tiny, -tiny,
                        [h, -h, np.nextafter(np.float32(h), np.float32(0)), 0.5]])
    if h > np.pi / 2:
        x = np.concatenate([x, [np.pi / 2, -np.pi / 2, np.pi / 2 + 1e-4]])
    x = x.astype(np.float32)
    x = x[np.abs(x) <= np.float32(h)]
    special = np.float32([0.0, -0.0, 1e-41, -1e-41, np.inf, np.nan, 2.0 ** f.s + 0.5])
    s, c = _run_sincos(tmp_path, half_width, scale, np.concatenate([x, special]))
    ms, mc = f.model(x)
    assert np.array_equal(s[:x.size].view(np.uint32), ms.view(np.uint32)), "sin differs from the model"
    assert np.array_equal(c[:x.size].view(np.uint32), mc.view(np.uint32)), "cos differs from the model"
    xd = x.astype(float)
    assert np.max(np.abs(s[:x.size] - scale * np.sin(xd))) <= f.sin_bound
    assert np.max(np.abs(c[:x.size] - scale * np.cos(xd))) <= f.cos_bound
    ss, cs = s[x.size:], c[x.size:]
    assert np.all(np.abs(cs[:4] - scale) <= f.cos_bound) and list(ss[:4]) == [0.0] * 4
    assert np.signbit(ss[1]) and np.signbit(ss[3]) and not np.signbit(ss[0])
    assert np.isnan(ss[4]) and np.isnan(cs[4]) and np.isnan(ss[5]) and np.isnan(cs[5])
    assert np.isfinite(ss[6]) and np.isfinite(cs[6])


def test_fast_reciprocal_is_within_3_ulp_of_the_exact_one(tmp_path, rng, avr_tools):
    """fh_finv(x) against the exact 1/x on 3,000 seeded operands over the whole exponent range and on
    every edge of its 64 seed intervals (the mantissas just below and above each, five of each): below
    3 units in the last place; powers of two exact; zero, infinite, NaN and out-of-range cases."""
    edges = []
    for j in range(129):
        m = np.float32(1.0 + j / 64)
        for _ in range(5):
            edges += [np.nextafter(m, np.float32(0)), m]
            m = np.nextafter(m, np.float32(4))
    edges = np.float32(edges)
    edges = edges[(edges >= 1) & (edges < 2)]
    rand = (rng.uniform(0.5, 1, 3000) * 2.0 ** rng.integers(-125, 126, 3000) * rng.choice([-1, 1], 3000))
    x = np.concatenate([edges, -edges * 8, rand.astype(np.float32)])
    special = np.float32([0.0, -0.0, np.inf, -np.inf, np.nan, 1e-40, 2.0 ** 127, 3e38, 0.5, -4.0, 2.0 ** -126])
    got = _run_fast_ops(tmp_path, 4, np.concatenate([x, special]), np.zeros(x.size + special.size))
    exact = 1.0 / x.astype(float)
    ulp = np.spacing(np.abs(exact).astype(np.float32)).astype(float)
    err = np.abs(got[:x.size] - exact) / ulp
    assert err.max() < 3.0, f"fh_finv: {err.max():.2f} ulp at {x[np.argmax(err)]!r}"
    s = got[x.size:]
    assert s[0] == np.inf and s[1] == -np.inf and s[2] == 0 and s[3] == 0 and np.signbit(s[3]) and np.isnan(s[4])
    assert s[5] == np.inf and s[6] == 0 and s[7] == 0 and s[8] == 2.0 and s[9] == -0.25 and s[10] == 2.0 ** 126


def _float_pairs(rng, n):
    """Random pairs of every sign and size, a quarter of them equal, with the special values paired
    with each other and with small and large numbers."""
    a, b = _operands(rng, n)
    b[: n // 4] = a[: n // 4]
    b[n // 4: n // 2] = -a[n // 4: n // 2]
    special = np.float32([0.0, -0.0, np.inf, -np.inf, np.nan, -np.nan, 1e-40, -1e-40, 1.0, -1.0, 3e38, -3e38])
    sa, sb = np.meshgrid(special, special)
    return np.concatenate([a, sa.ravel()]), np.concatenate([b, sb.ravel()])


def test_fast_max_min_and_compares_follow_ieee(tmp_path, rng, avr_tools):
    """fh_fmax/fh_fmin against the IEEE 754-2019 maximum and minimum (NaN if either operand is NaN, numpy's
    maximum/minimum; -0 < +0, so fh_fmax(-0, +0) = +0 and fh_fmin(+0, -0) = -0), and fh_flt/fh_fle
    against x < y and x <= y as 1 or 0 (0 with a NaN; -0 equals +0), bit for bit on 2,000 seeded pairs
    and every pair of the special values."""
    a, b = _float_pairs(rng, 2000)
    with np.errstate(invalid="ignore"):
        want = {6: np.maximum(a, b), 7: np.minimum(a, b), 8: (a < b).astype(np.float32),
                9: (a <= b).astype(np.float32)}
    for op, ref in want.items():
        got = _run_fast_ops(tmp_path, op, a, b).astype(np.float32)
        same = (got == ref) | (np.isnan(got) & np.isnan(ref))
        assert same.all(), f"op {op}: {a[~same][:3]} {b[~same][:3]} -> {got[~same][:3]}, want {ref[~same][:3]}"
        if op in (6, 7):  # equal magnitudes of opposite sign: the right one; -0 < +0
            nz = (a == -b) & (a != 0)
            assert np.array_equal(np.signbit(got[nz]), np.signbit(ref[nz]))
            zeros = (a == 0) & (b == 0)
            want_neg = (np.signbit(a) & np.signbit(b)) if op == 6 else (np.signbit(a) | np.signbit(b))
            assert np.array_equal(np.signbit(got[zeros]), want_neg[zeros]), f"op {op}: the sign of a zero"


def test_fast_finite_test_finds_every_infinite_and_nan(tmp_path, rng, avr_tools):
    """fh_finite on three floats: 0 when any of them is infinite or NaN (of either sign, any payload),
    1 otherwise, including the largest finite float and subnormals."""
    vals = np.float32([0.0, -0.0, 1.0, -2.5, 3.4028235e38, -3.4028235e38, 1e-45, np.inf, -np.inf, np.nan])
    nan_payload = np.array([0x7F800001, 0xFFC00000, 0x7FFFFFFF], np.uint32).view(np.float32)
    vals = np.concatenate([vals, nan_payload])
    idx = rng.integers(0, vals.size, (600, 3))
    idx[:vals.size, 0] = np.arange(vals.size)
    x = vals[idx]
    got = _run_fast_ops(tmp_path, 10, x[:, 0], x[:, 1], x[:, 2])
    assert np.array_equal(got, np.all(np.isfinite(x), axis=1).astype(float))


def _sqrt_expected(x: np.ndarray) -> np.ndarray:
    """fh_fsqrt's result for positive normal floats x by codegen/fast_sqrt.py's model."""
    from flyinghand_sym.codegen.fast_sqrt import model, radicand

    bits = x.astype(np.float32).view(np.uint32)
    e = ((bits >> 23) & 0xFF).astype(np.int64)
    m = ((bits & 0x7FFFFF) | 0x800000).astype(np.int64)
    odd = e % 2 == 1
    mant = np.where(odd, model(radicand(m, True)), model(radicand(m, False)))
    ep = (e + (e & 1)) // 2 + 63
    return ((ep << 23) | (mant & 0x7FFFFF)).astype(np.uint32).view(np.float32)


def test_fast_square_root_is_its_model_and_within_its_bound(tmp_path, rng, avr_tools):
    """fh_fsqrt in simavr: bit for bit codegen/fast_sqrt.py's model on 3,000 seeded positive floats of
    every size and on both sides of every seed-interval edge for both exponent parities, within the
    model's 2.3-ulp bound of the exact root; powers of 4 exact; zeros, subnormals, negatives,
    infinities and NaN as documented."""
    x = (rng.uniform(1, 4, 3000) * 2.0 ** rng.integers(-120, 120, 3000)).astype(np.float32)
    edges = np.array([j / 32 for j in range(32, 129)], np.float32)
    edges = np.concatenate([np.nextafter(edges, np.float32(0)), edges])
    edges = edges[(edges >= 1) & (edges < 4)]
    x = np.concatenate([x, edges, edges * 4, np.float32([1.0, 4.0, 16.0, 0.25, 2.0 ** -126, 3.4e38])])
    special = np.float32([0.0, -0.0, 1e-40, -1e-40, -1.0, -np.inf, np.inf, np.nan])
    got = _run_fast_ops(tmp_path, 11, np.concatenate([x, special]), np.zeros(x.size + special.size))
    got = got.astype(np.float32)
    same = got[:x.size] == _sqrt_expected(x)
    assert same.all(), f"fh_fsqrt differs from its model at {x[~same][:4]}"
    exact = np.sqrt(x.astype(float))
    ulp = np.spacing(exact.astype(np.float32)).astype(float)
    assert np.max(np.abs(got[:x.size] - exact) / ulp) < 2.3
    assert got[x.size - 6] == 1.0 and got[x.size - 5] == 2.0 and got[x.size - 4] == 4.0
    assert got[x.size - 3] == 0.5
    s = got[x.size:]
    assert s[0] == 0 and not np.signbit(s[0]) and s[1] == 0 and np.signbit(s[1]) and s[2] == 0 and s[3] == 0
    assert np.isnan(s[4]) and np.isnan(s[5]) and s[6] == np.inf and np.isnan(s[7])


@pytest.mark.slow
def test_fast_square_root_model_bound_holds_on_every_mantissa():
    """codegen/fast_sqrt.py's model on all 2^23 mantissas of both exponent parities: below 2.3 ulp of the
    exact root (and not loose: above 2 ulp), the seed keeps g0 below 2, and the template's table is
    sqrt_tables()."""
    from flyinghand_sym.codegen.c_export import fast_float_sources
    from flyinghand_sym.codegen.fast_sqrt import max_error_ulp, seed, sqrt_tables

    assert 2.0 < max_error_ulp() < 2.3
    y0, g0 = seed(np.arange(1 << 22, 1 << 24, dtype=np.int64))
    assert g0.max() < 1 << 24 and y0.max() <= 1 << 15  # the routine's 24-bit g0 and 16-bit y0
    text = fast_float_sources()["fh_fsqrt.S"]
    table = [int(v, 16) for ln in text.split(".Lsq_table:")[1].splitlines() if ".byte" in ln
             for v in ln.split(".byte")[1].split(",")]
    A, B = sqrt_tables()
    assert table == [b for a, bb in zip(A.tolist(), B.tolist()) for b in (a & 0xFF, a >> 8, bb & 0xFF, bb >> 8)]


def test_fast_reciprocal_seed_table_is_its_formula():
    from flyinghand_sym.codegen.c_export import fast_float_sources

    text = fast_float_sources()["fh_finv.S"]
    table = [int(v) for ln in text.split(".Linv_seed:")[1].splitlines() if ".byte" in ln
             for v in ln.split(".byte")[1].split(",")]
    assert table == [round(128 / (0.5 + (j + 0.5) / 128)) for j in range(64)]


def test_twice_is_exactly_the_double(tmp_path, rng, avr_tools):
    a = (rng.normal(0, 1, 2000) * 10.0 ** rng.uniform(-37, 37, 2000)).astype(np.float32)
    special = np.float32([0.0, -0.0, np.inf, -np.inf, np.nan, 1e-40, 1.7e38, -3.4e38, 2.0 ** -126])
    got = _run_fast_ops(tmp_path, 5, np.concatenate([a, special]), np.zeros(a.size + special.size))
    normal = np.abs(a) >= np.float32(2.0 ** -126)
    assert normal.sum() > 1900 and np.array_equal(got[:a.size][normal].astype(np.float32), 2 * a[normal])
    assert np.all(got[:a.size][~normal] == 0)  # subnormal operands count as zero, as in fh_fadd
    s = got[a.size:]
    assert s[0] == 0 and s[1] == 0 and s[2] == np.inf and s[3] == -np.inf and np.isnan(s[4]) and s[5] == 0
    assert s[6] == np.float32(3.4e38) and s[7] == -np.inf and s[8] == 2.0 ** -125
