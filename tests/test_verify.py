"""Passivity, poles and the sampled loop: boundaries just inside and just outside, and independent
formulas for every number the report states."""

import json
import subprocess
import sys

import numpy as np
import pytest

from flyinghand_sym.control import linear
from flyinghand_sym.control.impedance import loop_gains
from flyinghand_sym.verify import passivity
from flyinghand_sym.verify.manipulator import symbolic_closed_loop, verify_manipulator

pytestmark = pytest.mark.cvxopt


@pytest.mark.parametrize("m, K, D", [(0.25, 100.0, 7.0), (0.4, 30.0, 0.5), (1.0, 400.0, 12.0)])
def test_ofp_index_equals_damping_and_boundary(m, K, D):
    sys_ = linear.loop_ss(m, [K] * 3, [D] * 3)
    idx = passivity.passivity_indices(sys_)
    assert idx.ofp_index == pytest.approx(D, rel=1e-6)
    assert abs(idx.ifp_index) < 1e-6
    # one axis of (13): passive with its index shifted by D - 1e-6, not by D + 1e-6
    axis = linear.loop_ss(m, [K], [D])
    assert passivity.is_passive(passivity.shifted_by_output_feedback(axis, D - 1e-6))
    assert not passivity.is_passive(passivity.shifted_by_output_feedback(axis, D + 1e-6))
    # the 3-axis LMI is solved to a looser tolerance by cvxopt: its boundary at +-1e-4
    assert passivity.is_passive(passivity.shifted_by_output_feedback(sys_, D - 1e-4))
    assert not passivity.is_passive(passivity.shifted_by_output_feedback(sys_, D + 1e-4))


def test_not_output_strictly_passive_is_reported_not_raised():
    # no damping: lossless, passive but not output strictly passive
    idx = passivity.passivity_indices(linear.loop_ss(0.25, [100.0] * 3, [0.0] * 3))
    assert idx.ofp_index is None or idx.ofp_index <= 1e-6
    if idx.ofp_index is None:
        assert "not output strictly passive" in idx.ofp_note
    # negative damping: active; its OFP index is the (negative) damping
    idx = passivity.passivity_indices(linear.loop_ss(0.25, [100.0] * 3, [-1.0] * 3))
    assert idx.ofp_index == pytest.approx(-1.0, rel=1e-6) and "not output strictly passive" in idx.ofp_note
    assert not idx.passive
    # force -> position of the same loop (relative degree 2): the LMI is infeasible, reported as such
    import control as ct

    s = linear.loop_ss(0.25, [100.0], [7.0])
    idx = passivity.passivity_indices(ct.ss(s.A, s.B, np.array([[1.0, 0.0]]), 0))
    assert idx.ofp_index is None and idx.ofp_note.startswith("not output strictly passive (LMI infeasible)")


def test_poles_damping_and_observability_against_closed_form():
    m, w, z = 0.3, 15.0, 0.6
    K, D = m * w * w, 2 * z * m * w
    sys_ = linear.loop_ss(m, [K] * 3, [D] * 3)
    p = linear.poles(sys_)
    expect = np.array([-z * w - 1j * w * np.sqrt(1 - z * z)] * 3 + [-z * w + 1j * w * np.sqrt(1 - z * z)] * 3)
    np.testing.assert_allclose(np.sort_complex(p), np.sort_complex(expect), rtol=1e-10)
    wn, zeta, _ = linear.damping(sys_)
    np.testing.assert_allclose(wn, w, rtol=1e-10)
    np.testing.assert_allclose(zeta, z, rtol=1e-10)
    obs, rank, n = linear.zero_state_observable(sys_)
    assert obs and rank == n == 6
    # a loop with no stiffness is not zero-state observable: p can sit anywhere with p' = 0
    assert not linear.zero_state_observable(linear.loop_ss(m, [0.0] * 3, [D] * 3))[0]


def _explicit_sampled(m, K, D, T):
    """ZOH double integrator with the law one sample late, written out by hand (per axis)."""
    return np.array([[1.0, T, T * T / (2 * m)], [0.0, 1.0, T / m], [-K, -D, 0.0]])


@pytest.mark.parametrize("m, K, D", [(0.25, 100.0, 7.0), (0.55, 100.0, 7.0), (0.25, 900.0, 2.0)])
def test_sampled_loop_and_its_limit(m, K, D):
    T = 0.002
    rho = linear.spectral_radius(linear.sampled_loop(m, [K], [D], T))
    assert rho == pytest.approx(np.max(np.abs(np.linalg.eigvals(_explicit_sampled(m, K, D, T)))), rel=1e-10)
    Tmax = linear.max_stable_sample_time(m, [K], [D])
    below = np.max(np.abs(np.linalg.eigvals(_explicit_sampled(m, K, D, Tmax * (1 - 1e-6)))))
    above = np.max(np.abs(np.linalg.eigvals(_explicit_sampled(m, K, D, Tmax * (1 + 1e-6)))))
    assert below < 1.0 < above
    # the 3-axis loop has the same limit
    assert linear.max_stable_sample_time(m, [K] * 3, [D] * 3) == pytest.approx(Tmax, rel=1e-6)


@pytest.mark.slow
def test_verify_flags_a_loop_rate_below_the_limit(params, tmp_path):
    g = loop_gains(params, "manipulator")
    Tmax = linear.max_stable_sample_time(g.mass, [g.stiffness] * 3, [g.damping] * 3,
                                         rate_filter=params.firmware.rate_filter)   # the law as the firmware runs it
    slow = tmp_path / "slow.toml"
    slow.write_text(f"[firmware]\nloop_rate = {1.0 / (Tmax * 1.01)}\n")
    from flyinghand_sym.params import load_params

    res = verify_manipulator(load_params(slow))
    assert res["verdict"] == "fail"
    assert any("sampled loop unstable at T" in r for r in res["reasons"])
    fast = tmp_path / "fast.toml"
    fast.write_text(f"[firmware]\nloop_rate = {1.0 / (Tmax * 0.99)}\n[verify]\nmax_payload = 0.15\n")
    res = verify_manipulator(load_params(fast))
    assert not any("sampled loop unstable at T" in r for r in res["reasons"])


def test_unstable_sampled_loops_names_the_loop_just_outside_its_limit(params, tmp_path):
    """The simulation's hint on a divergence: the gripper loop (w = 30 rad/s at 250 Hz by default) with its
    natural frequency 1 % inside and 1 % outside the one where the sampled loop's limit meets 1 / loop_rate
    (the limit scales as 1 / w at a fixed damping ratio); the other loops stay stable throughout."""
    from flyinghand_sym.params import load_params

    assert linear.unstable_sampled_loops(params) == []
    g = params.gains.gripper
    T = 1.0 / params.firmware.loop_rate
    w_crit = g.natural_frequency * linear.max_stable_sample_time(
        1.0, [g.natural_frequency ** 2], [2 * g.damping_ratio * g.natural_frequency],
        rate_filter=params.firmware.rate_filter) / T
    for scale, unstable in ((0.99, False), (1.01, True)):
        f = tmp_path / f"g{scale}.toml"
        f.write_text(f"[gains.gripper]\nnatural_frequency = {float(w_crit * scale)!r}\n")
        loops = linear.unstable_sampled_loops(load_params(f))
        if not unstable:
            assert loops == []
            continue
        head = (f"gripper loop (gains.gripper.natural_frequency = {w_crit * scale:g} rad/s at {1 / T:g} Hz: "
                "spectral radius ")
        assert len(loops) == 1 and loops[0].startswith(head), loops
        assert float(loops[0][len(head):].rstrip(")")) >= 1.0


def test_symbolic_closed_loop_and_storage_identity():
    cl = symbolic_closed_loop()
    assert cl["residual_is_zero"]
    assert cl["proof"].holds
    # the identity is not vacuous: a wrong damping term breaks it
    s = cl["symbols"]
    wrong = cl["ddp"] + sp_matrix_bump(s)
    bad = passivity.prove_storage_identity(s["m"] + s["m_pl"], s["K"], s["D"], s["p"], s["dp"], s["p_ref"], s["d"],
                                           wrong)
    assert not bad.holds


def sp_matrix_bump(s):
    import sympy as sp

    return sp.Matrix([s["dp"][0] / (s["m"] + s["m_pl"]), 0, 0])


@pytest.mark.slow
def test_verify_cli_writes_json_report_and_plots(tmp_path):
    out = tmp_path / "v.json"
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "verify", "--json", str(out), "--strict"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    m = doc["subsystems"]["manipulator"]
    for key in ("stiffness", "damping", "ofp_index", "ifp_index", "poles", "zero_state_observable", "verdict"):
        assert key in m, key
    for key in ("sample_time_s", "spectral_radius", "max_stable_sample_time_s"):
        assert key in m["discrete"], key
    u = doc["subsystems"]["uav"]
    for key in ("stiffness", "damping", "ofp_index", "ifp_index", "poles", "zero_state_observable", "verdict",
                "attitude", "hover", "cascade"):
        assert key in u, key
    assert u["discrete"]["sample_time_s"] == pytest.approx(0.01)
    gr = doc["subsystems"]["gripper"]
    assert set(gr["states"]) == {"free_flight", "dock", "aerial_grasp"} and gr["verdict"] == "pass"
    for key in ("G_rank", "G_condition", "force_closure", "max_pull_N"):
        assert key in gr["grasp"], key
    assert m["verdict"] == "pass" and doc["verdict"] == "pass"
    # the design mass: the effector with the gripper (0.35 kg) and with the object (0.40 kg), their geometric mean
    mm = (0.35 * 0.40) ** 0.5
    assert m["mass_kg"] == pytest.approx(mm) and m["stiffness"] == pytest.approx(mm * 15.0 ** 2)
    assert m["damping"] == pytest.approx(2 * 0.8 * mm * 15.0)
    assert m["ofp_index"] == pytest.approx(m["damping"], rel=1e-6)
    assert m["discrete"]["sample_time_s"] == pytest.approx(1 / 250.0)
    assert m["discrete"]["spectral_radius"] < 1 and m["discrete"]["max_stable_sample_time_s"] > 1 / 250.0
    assert len(m["poles"]) == 6 and all(p[0] < 0 for p in m["poles"])
    assert m["workspace_sweep"]["max_pole_deviation_rel"] < 1e-6
    md = (tmp_path / "v.md").read_text()
    assert "verdict **PASS**" in md and f"{m['ofp_index']:.6g}" in md
    for png in ("v_manipulator_poles.png", "v_manipulator_bode.png", "v_manipulator_step.png",
                "v_manipulator_nyquist.png", "v_gripper_nyquist.png", "v_attitude_pitch_nyquist.png"):
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"({png})" in md
    # margins, continuous and sampled, and the sampled port's passivity, in the JSON and the report
    mg = m["discrete"]["margins"]
    assert mg["continuous"]["gain_margin"] == "inf" and 0 < mg["sampled"]["phase_margin_deg"] < 90
    assert mg["sampled"]["phase_margin_deg"] < mg["continuous"]["phase_margin_deg"]
    assert f"{mg['sampled']['phase_margin_deg']:.3g} |" in md and "| delay margin (ms) |" in md
    port = m["discrete"]["port"]
    assert port["ofp"] < 0 and port["port_damping"] == 0 and port["max_passive_sample_time_s"] is None
    assert f"needs {-port['ofp']:.4g} N*s/m of physical damping" in md
    assert m["ofp_required"] == pytest.approx(0.5 * m["damping"])
    assert m["ofp_margin"] == pytest.approx(0.5 * m["damping"])


@pytest.mark.slow
def test_verify_strict_fails_on_a_failing_verdict(tmp_path):
    slow = tmp_path / "slow.toml"
    slow.write_text("[firmware]\nloop_rate = 20.0\n")
    r = subprocess.run([sys.executable, "-m", "flyinghand_sym.cli", "verify", "--json", str(tmp_path / "v.json"),
                        "--params", str(slow), "--strict"], capture_output=True, text=True)
    assert r.returncode == 1
    assert "sampled loop unstable" in r.stderr.strip().splitlines()[-1]
    assert json.loads((tmp_path / "v.json").read_text())["verdict"] == "fail"


@pytest.mark.slow
def test_uav_verification_numbers(params):
    from flyinghand_sym.verify.uav import cascade_ss, verify_uav

    r = verify_uav(params)
    assert r["verdict"] == "pass", r["reasons"]
    q = params.quadrotor
    w, z = params.gains.uav.natural_frequency, params.gains.uav.damping_ratio
    m = ((q.mass + 0.35) * (q.mass + 0.40)) ** 0.5     # the UAV with its stack, free and grasped
    assert r["mass_kg"] == pytest.approx(m)
    assert r["stiffness"] == pytest.approx(m * w * w) and r["damping"] == pytest.approx(2 * z * m * w)
    assert r["ofp_index"] == pytest.approx(r["damping"], rel=1e-6)
    assert r["attitude"]["time_scale_ratio"] == pytest.approx(params.gains.attitude.natural_frequency / w)
    for h in r["hover"].values():
        assert h["relative_error"] < 1e-12
    # the cascade: with no manipulator coupling (K = D = 0, no payload) the UAV's poles are those of its
    # own loop with the manipulator's mass added, and the effector's are zero
    A = cascade_ss(q.mass, r["stiffness"], r["damping"], 0.25, 0.0, 0.0, 0.0)
    ev = np.sort_complex(np.linalg.eigvals(A)[np.abs(np.linalg.eigvals(A)) > 1e-9])
    expect = np.sort_complex(np.roots([q.mass + 0.25, r["damping"], r["stiffness"]]))
    np.testing.assert_allclose(ev, expect, rtol=1e-9)


@pytest.mark.slow
def test_a_slow_attitude_loop_fails_the_time_scale_check(tmp_path):
    from flyinghand_sym.params import load_params
    from flyinghand_sym.verify.uav import verify_uav

    p = tmp_path / "slow.toml"
    p.write_text("[gains.attitude]\nnatural_frequency = 12.0\n")
    r = verify_uav(load_params(p))
    assert r["verdict"] == "fail" and any("faster than the position loop" in x for x in r["reasons"])


@pytest.mark.slow
@pytest.mark.parametrize("scale, ok", [(0.99, False), (1.01, True)])
def test_separations_from_the_manipulator_just_inside_and_outside_their_requirement(tmp_path, scale, ok):
    """The attitude loop against the manipulator's (requirements.attitude_over_manipulator) and the gripper's
    against the manipulator's (requirements.gripper_over_manipulator), 1 % either side of the requirement."""
    from flyinghand_sym.params import load_params
    from flyinghand_sym.verify.gripper import verify_gripper
    from flyinghand_sym.verify.uav import verify_uav

    base = load_params()
    w_m = base.gains.manipulator.natural_frequency
    p = tmp_path / "sep.toml"
    p.write_text(f"[gains.attitude]\nnatural_frequency = {scale * w_m * base.requirements.attitude_over_manipulator}\n"
                 f"[gains.gripper]\nnatural_frequency = {scale * w_m * base.requirements.gripper_over_manipulator}\n")
    params = load_params(p)
    r = verify_uav(params)
    sep = r["attitude"]["separations"][1]
    assert sep["slower"] == "manipulator"
    assert sep["ratio"] == pytest.approx(scale * base.requirements.attitude_over_manipulator)
    assert sep["ok"] is ok and (r["verdict"] == "pass") is ok, r["reasons"]
    assert ok or any("faster than the manipulator loop" in x for x in r["reasons"])
    assert sep["reason"] and sep["parameter"] == "requirements.attitude_over_manipulator"
    # the lag of a second-order loop (z) at w: atan2(2 z w / w_a, 1 - (w / w_a)^2)
    z, rr = params.gains.attitude.damping_ratio, 1 / sep["ratio"]
    assert sep["phase_lag_deg"] == pytest.approx(np.degrees(np.arctan2(2 * z * rr, 1 - rr ** 2)))
    g = verify_gripper(params)
    assert g["separation"]["ok"] is ok and (g["verdict"] == "pass") is ok, g["reasons"]


def test_default_separations_are_reported(params):
    from flyinghand_sym.verify.uav import verify_uav

    seps = verify_uav(params)["attitude"]["separations"]
    assert [s["slower"] for s in seps] == ["position", "manipulator"]
    assert seps[1]["ratio"] == pytest.approx(params.gains.attitude.natural_frequency
                                             / params.gains.manipulator.natural_frequency)


@pytest.mark.parametrize("state", [0, 2])
def test_coupled_generated_loop_matches_the_hand_derived_cascade(params, state):
    """The UAV + delta closed loop assembled from the generated functions (rootfinder on the algebraic
    loop), linearised at hover, has the poles of the hand-derived cascade model, three axes of it."""
    from flyinghand_sym.control.impedance import loop_gains
    from flyinghand_sym.control.uav import stack_mass
    from flyinghand_sym.verify.manipulator import pole_set_distance
    from flyinghand_sym.verify.uav import cascade_ss, coupled_linearisation

    lin = coupled_linearisation(params, state)
    assert lin["equilibrium_residual"] < 1e-10
    gu = loop_gains(params, "uav")
    gm = loop_gains(params, "manipulator")
    m_pl = stack_mass(params, state) - params.manipulator.mass
    hand = np.linalg.eigvals(cascade_ss(params.quadrotor.mass, gu.stiffness, gu.damping, params.manipulator.mass,
                                        m_pl, gm.stiffness, gm.damping))
    assert pole_set_distance(lin["poles"], np.tile(hand, 3)) < 1e-8 * np.max(np.abs(hand))
    assert lin["stable"]


def test_gripper_verification_and_the_grasp_lps(params):
    from flyinghand_sym.verify.gripper import (
        _cone_edges,
        force_closure,
        max_pull,
        verify_gripper,
    )

    r = verify_gripper(params)
    assert r["verdict"] == "pass", r["reasons"]
    assert r["ofp_index"] == pytest.approx(r["damping"], rel=1e-6)
    assert r["grasp"]["G_rank"] == 6 and r["grasp"]["force_closure"]
    # the contacts' friction element is checked to dissipate (20,000 sampled states)
    assert r["friction"]["dissipative"] and r["friction"]["states"] == 20000
    assert r["friction"]["min_dissipation_W"] >= -1e-12
    # the pull LP on an antipodal pinch along x with normal forces N: it holds 2 mu' N along z, mu' the
    # inscribed pyramid's friction
    from flyinghand_sym.models.contact import grasp_matrix
    from flyinghand_sym.numeric.bridge import evaluate

    R, N, mu = 0.03, 2.0, 0.5
    p = np.zeros((7, 3))
    nrm = np.tile([0.0, 0.0, 1.0], (7, 1))
    p[0], nrm[0] = [-R, 0, 0], [1, 0, 0]
    p[1], nrm[1] = [R, 0, 0], [-1, 0, 0]
    G = evaluate(grasp_matrix(7), p_c=p.ravel(), n_c=nrm.ravel())["G"].reshape(6, 21, order="F")
    fn = np.zeros(7)
    fn[:2] = N
    # the contacts. first tangents are -e_z and +e_z (normals near -+e_x); along them the inscribed octagon
    # reaches mu cos(pi/8)
    assert np.allclose(G[:3, 0], [0, 0, -1]) and np.allclose(G[:3, 3], [0, 0, 1])
    assert np.max(_cone_edges(mu)[:, 0]) == pytest.approx(mu * np.cos(np.pi / 8))
    assert max_pull(G, fn, mu) == pytest.approx(2 * N * mu * np.cos(np.pi / 8), rel=1e-6)
    # two antipodal point contacts cannot resist a torque about their axis: not force closure
    touching = np.zeros(7, bool)
    touching[:2] = True
    assert not force_closure(G, touching, mu)["force_closure"]


@pytest.mark.slow
@pytest.mark.parametrize("wn", [1e5, 0.05])  # 1e5 rad/s: the top of the range, a response well inside one sample
def test_step_plot_covers_a_loop_far_faster_or_slower_than_the_sampling(wn):
    """The force-step plot of a loop whose natural frequency is far above the loop rate (its whole
    continuous response inside one sample, which once left a single sample for the sampled step and
    raised inside python-control) or far below it: it is drawn."""
    import tomllib

    from flyinghand_sym.params import default_toml_text, params_from_dict
    from flyinghand_sym.verify.gripper import verify_gripper
    from flyinghand_sym.verify.report import loop_plots

    d = tomllib.loads(default_toml_text())
    d["gains"]["gripper"]["natural_frequency"]["value"] = wn
    r = verify_gripper(params_from_dict(d))
    assert r["passive"] is not None
    pngs = loop_plots(r, "gripper")
    assert pngs["gripper_step.png"].startswith(b"\x89PNG")


def test_verdicts_are_typed_and_serialise_to_the_documented_keys(params):
    import json

    from flyinghand_sym.control.impedance import loop_gains
    from flyinghand_sym.verify.gripper import verify_gripper
    from flyinghand_sym.verify.report import jsonable
    from flyinghand_sym.verify.results import DiscreteLoop, GripperVerdict, LoopAnalysis

    r = verify_gripper(params)
    assert isinstance(r, GripperVerdict) and isinstance(r.loop, LoopAnalysis)
    assert isinstance(r.loop.discrete, DiscreteLoop)
    assert r.gains == loop_gains(params, "gripper")
    d = json.loads(json.dumps(jsonable(r)))
    assert d == json.loads(json.dumps(jsonable(r.as_dict())))
    # the keys of every loop's JSON, as they were before the results were typed
    loop_keys = {"paper", "closed_loop", "mass_kg", "natural_frequency_rad_s", "damping_ratio_design", "stiffness",
                 "stiffness_unit", "damping", "damping_unit", "storage_function", "storage_identity_proven",
                 "ofp_index", "ofp_expected", "ofp_required", "ofp_note", "ofp_margin", "ifp_index", "ifp_note",
                 "ifp_tolerance",
                 "passive", "zero_state_observable", "observability_rank", "n_states", "poles", "natural_frequency",
                 "damping_ratio", "bandwidth_rad_s", "discrete", "lemma_6_7", "requirements", "verdict", "reasons"}
    assert set(d) == loop_keys | {"separation", "states", "weight_feedforward", "grasp", "friction", "gain_range"}
    assert set(d["discrete"]) == {"sample_time_s", "loop_rate_hz", "delay_samples", "hold", "poles", "spectral_radius",
                                  "max_stable_sample_time_s", "sample_time_margin", "sweep", "rate_filter",
                                  "margins", "port"}
    assert d["verdict"] == r.verdict == "pass" and d["reasons"] == []
    disc = r.loop.discrete
    assert r["discrete"]["sample_time_margin"] == disc.max_stable_sample_time_s / disc.sample_time_s


def firmware_law_grows(m: float, k: float, d: float, T: float, a: float, ticks: int = 4000) -> bool:
    """The mass under the firmware's law stepped by hand as FlyingHandFirmware's loop() runs it (no
    python-control): each tick it reads the position its ADC sweep took a tick before, filters the rate
    from two readings (dtheta += a ((theta - theta_prev) / T - dtheta)), and the force it computes holds
    over the tick. True when a 1 mm start grows."""
    x, v, reading, prev, rate = 1e-3, 0.0, 1e-3, 1e-3, 0.0
    for _ in range(ticks):
        now = reading                          # the sweep started a tick ago
        rate += a * ((now - prev) / T - rate)
        prev = now
        f = -k * now - d * rate
        reading = x                            # the next sweep starts now
        x, v = x + v * T + 0.5 * f / m * T ** 2, v + f / m * T
    return abs(x) > 1e-3


@pytest.mark.parametrize("k, d, a", [(100.0, 7.0, 0.3), (800.0, 3.5, 0.3), (25.0, 14.0, 1.0), (900.0, 2.0, 0.5)])
def test_the_firmware_law_sampled_as_the_firmware_runs_it(k, d, a):
    """control.linear.sampled_loop with the rate filter against the firmware's loop stepped by hand: the
    spectral radius decides the same growth (a 1 mm start over 4,000 ticks), and the 5-state matrix has
    the trajectory's decay rate (its spectral radius from the stepped motion's envelope)."""
    m, T = 0.25, 1.0 / 250
    rho = linear.spectral_radius(linear.sampled_loop(m, [k], [d], T, rate_filter=a))
    assert (rho >= 1.0) == firmware_law_grows(m, k, d, T, a), rho
    sd = linear.sampled_loop(m, [k], [d], T, rate_filter=a)
    z = np.array([1e-3, 0.0, 1e-3, 1e-3, 0.0])   # x, v, the reading, the one before, the rate
    x, v, reading, prev, rate = 1e-3, 0.0, 1e-3, 1e-3, 0.0
    for _ in range(50):                          # the matrix and the hand-stepped loop, state for state
        now = reading
        rate += a * ((now - prev) / T - rate)
        prev = now
        f = -k * now - d * rate
        reading = x
        x, v = x + v * T + 0.5 * f / m * T ** 2, v + f / m * T
        z = sd.A @ z
        np.testing.assert_allclose(z, [x, v, reading, prev, rate], rtol=1e-9, atol=1e-15)


def test_the_gain_range_check_finds_a_range_whose_sampled_loop_grows():
    """verify.loop.gain_range against the loop stepped by hand (the mass under a force held over each tick,
    computed one tick late from the measured position and velocity, no python-control): over 0.25x to 4x the
    designed gains the stiffest, least damped corner grows and gain_range says unstable there; over the
    default 0.5x to 2x every corner's motion decays and gain_range says stable. The same with the law as
    the firmware runs it (its rate filter), as verify checks the range."""
    from flyinghand_sym.params import load_params
    from flyinghand_sym.verify.loop import gain_range, range_reasons

    p = load_params()
    K, D, T = 100.0, 7.0, 1.0 / p.firmware.loop_rate   # the designed manipulator gains (N/m, N*s/m)
    m = p.manipulator.mass + p.payload.gripper_mass

    def grows(k: float, d: float) -> bool:
        x, v, f = 1e-3, 0.0, 0.0
        for _ in range(4000):
            f_next = -k * x - d * v                      # measured now, applied from the next tick
            x, v = x + v * T + 0.5 * f / m * T ** 2, v + f / m * T
            f = f_next
        return abs(x) > 1e-3

    wide = gain_range([m], K, D, 0.25, 4.0, T, n=5)
    assert not wide["stable"] and range_reasons(wide, "manipulator")
    assert grows(wide["worst"]["K_N_m"], wide["worst"]["D_N_s_m"])
    narrow = gain_range([m], K, D, p.firmware.gain_min_factor, p.firmware.gain_max_factor, T, n=5)
    assert narrow["stable"] and narrow["corners_passive"] and not range_reasons(narrow, "manipulator")
    for fk in (p.firmware.gain_min_factor, p.firmware.gain_max_factor):
        for fd in (p.firmware.gain_min_factor, p.firmware.gain_max_factor):
            assert not grows(fk * K, fd * D)
    a = p.firmware.rate_filter
    wide = gain_range([m], K, D, 0.25, 4.0, T, n=5, rate_filter=a)
    assert not wide["stable"] and firmware_law_grows(m, wide["worst"]["K_N_m"], wide["worst"]["D_N_s_m"], T, a)
    narrow = gain_range([m], K, D, p.firmware.gain_min_factor, p.firmware.gain_max_factor, T, n=5, rate_filter=a)
    assert narrow["stable"] and not range_reasons(narrow, "manipulator")
    for fk in (p.firmware.gain_min_factor, p.firmware.gain_max_factor):
        for fd in (p.firmware.gain_min_factor, p.firmware.gain_max_factor):
            assert not firmware_law_grows(m, fk * K, fd * D, T, a)
