"""Hunt-Crossley contacts with friction and the grasp matrix, against independent evaluations."""

import numpy as np
import pytest
from conftest import assert_rel

from flyinghand_sym.models import contact as cm
from flyinghand_sym.numeric.bridge import evaluate, to_casadi


def test_zero_force_at_zero_penetration_and_never_pulling(params, rng):
    sf = cm.contact_force(params.contact)
    for dd in (-5.0, 0.0, 3.0):
        for d in (0.0, -1e-3):
            z = rng.normal(0, 1e-4, 2)
            r = evaluate(sf, penetration=d, penetration_rate=dd, v_t=rng.normal(0, 1, 2), z=z)
            assert np.all(r["f_c"] == 0)
            # an open contact's bristle relaxes to zero
            assert_rel(r["dz"], -params.contact.bristle_relaxation * z, 1e-12, "z' of an open contact")
    F = to_casadi(sf)
    d, dd = rng.uniform(-1e-3, 2e-3, 2000), rng.normal(0, 3.0, 2000)
    vt, z = rng.normal(0, 0.1, (2, 2000)), rng.normal(0, 1e-4, (2, 2000))
    fn = np.asarray(F.map(2000)(d, dd, vt, z)[0]).reshape(3, -1)[2]
    assert np.all(fn >= 0)
    # separating fast enough releases (1 + lambda d' < 0), and the force is the law elsewhere
    c = params.contact
    law = c.stiffness * np.maximum(d, 0) ** c.exponent * (1 + c.damping * dd)
    np.testing.assert_allclose(fn, np.maximum(law, 0), rtol=1e-12, atol=1e-12)


def _loaded(c, fn):
    """The penetration (m) at which a contact at rest carries f_n (N)."""
    return (fn / c.stiffness) ** (1 / c.exponent)


def test_friction_dissipates_and_its_spring_never_exceeds_mu_fn(params, rng):
    """The friction element is passive: F . v_t - d/dt(sigma_0 |z|^2 / 2) >= 0 at any state (the
    bristle's storage, z' from the law), and its elastic part is at most mu f_n."""
    c = params.contact
    F = to_casadi(cm.contact_force(c))
    n = 4000
    fn = 10 ** rng.uniform(-3, 1, n)
    d = _loaded(c, fn)
    zss = c.friction * fn / c.bristle_stiffness
    z = rng.normal(0, 1, (2, n)) * zss * rng.uniform(0, 2.5, n)  # inside, in the transition and beyond z_ss
    v = rng.normal(0, 1, (2, n)) * 10 ** rng.uniform(-6, 0, n)
    f, dz, power = (np.asarray(a) for a in F.map(n)(d, np.zeros(n), v, z))
    f = f.reshape(3, -1)
    dz = dz.reshape(2, -1)
    np.testing.assert_allclose(f[2], fn, rtol=1e-12)
    np.testing.assert_allclose(power.ravel(), np.sum(f[:2] * v, axis=0), rtol=1e-12, atol=1e-300)
    D = np.sum(f[:2] * v, axis=0) - c.bristle_stiffness * np.sum(z * dz, axis=0)
    assert np.all(D >= -1e-12 * (np.abs(np.sum(f[:2] * v, axis=0)) + 1e-12)), np.min(D)
    # at rest (v_t = 0, no flow, z'_el = 0) the force is the bristle's elastic part
    at_rest = np.asarray(F.map(n)(d, np.zeros(n), np.zeros((2, n)), z)[0]).reshape(3, -1)
    spring = np.hypot(at_rest[0], at_rest[1])
    assert np.all(spring <= c.friction * fn * (1 + 1e-12))


@pytest.mark.slow
@pytest.mark.parametrize("v_in", [0.05, 0.3, 1.0])
def test_impact_restitution_matches_the_model_prediction(params, v_in):
    """A mass dropped on the contact at v_in leaves at e(v_in) v_in, e from the closed-form relation."""
    sf = cm.contact_force(params.contact)
    F = to_casadi(sf)
    m = 0.05

    def acc(d, dd):
        return -float(np.asarray(F(d, dd, np.zeros(2), np.zeros(2))[0]).reshape(-1)[2]) / m

    d, dd, dt = 0.0, v_in, 1e-6
    steps = 0
    while True:  # RK4 on (d, d') until the contact opens again
        k1 = (dd, acc(d, dd))
        k2 = (dd + dt / 2 * k1[1], acc(d + dt / 2 * k1[0], dd + dt / 2 * k1[1]))
        k3 = (dd + dt / 2 * k2[1], acc(d + dt / 2 * k2[0], dd + dt / 2 * k2[1]))
        k4 = (dd + dt * k3[1], acc(d + dt * k3[0], dd + dt * k3[1]))
        d_new = d + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        dd = dd + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        steps += 1
        if d_new < 0 and steps > 10:
            break
        d = d_new
    e_sim = -dd / v_in
    e_model = cm.restitution(params.contact.damping, v_in)
    assert e_sim == pytest.approx(e_model, rel=2e-3)
    assert 0 < e_model < 1
    lost = 0.5 * m * v_in ** 2 * (1 - e_model ** 2)
    assert 0.5 * m * (v_in ** 2 - dd ** 2) == pytest.approx(lost, rel=5e-3)


def _random_frame(rng):
    n = rng.normal(size=3)
    return n / np.linalg.norm(n)


def test_grasp_matrix_equals_the_summed_wrench(params, rng):
    sf = cm.grasp_matrix(7)
    for _ in range(10):
        p = rng.normal(0, 0.03, (7, 3))
        n = np.array([_random_frame(rng) for _ in range(7)])
        n[0] = [0.99, 0.1, 0.0]  # exercise the near-x tangent branch
        r = evaluate(sf, p_c=p.reshape(-1), n_c=(n * rng.uniform(0.5, 2, (7, 1))).reshape(-1))
        assert r["status"][0] == 0
        G = r["G"].reshape(6, 21, order="F")
        f = rng.normal(0, 1, 21)
        F, M = np.zeros(3), np.zeros(3)
        for i in range(7):
            Ri = G[:3, 3 * i:3 * i + 3]
            assert_rel(Ri.T @ Ri, np.eye(3), 1e-12, "contact frame orthonormal")
            assert_rel(Ri[:, 2], n[i] / np.linalg.norm(n[i]), 1e-12, "third axis is the normal")
            assert np.linalg.det(Ri) == pytest.approx(1.0)
            fw = Ri @ f[3 * i:3 * i + 3]
            F += fw
            M += np.cross(p[i], fw)
        assert_rel(G @ f, np.concatenate([F, M]), 1e-12, "G f")


def test_grasp_matrix_rank_of_a_seven_point_grasp_of_a_sphere(params):
    """Six phalanges at +-40 deg latitude around a sphere at 120 deg, and the palm: rank 6."""
    R = 0.03
    pts, nrm = [], []
    for k in range(3):
        phi = 2 * np.pi * k / 3
        for lat in (np.radians(-40), np.radians(20)):
            x = R * np.array([np.cos(lat) * np.cos(phi), np.cos(lat) * np.sin(phi), np.sin(lat)])
            pts.append(x)
            nrm.append(-x / R)
    pts.append([0, 0, -R])
    nrm.append([0, 0, 1.0])
    G = evaluate(cm.grasp_matrix(7), p_c=np.ravel(pts), n_c=np.ravel(nrm))["G"].reshape(6, 21, order="F")
    s = np.linalg.svd(G, compute_uv=False)
    assert np.sum(s > 1e-9 * s[0]) == 6


def test_zero_normal_is_reported(params):
    r = evaluate(cm.grasp_matrix(7), p_c=np.zeros(21), n_c=np.r_[np.zeros(3), np.ones(18)])
    assert r["status"][0] == 1


def _block_on_contact(params, fn, load, t_end, n_out):
    """An object of 50 g on one loaded contact (f_n held, the phalanx at rest), pushed along the tangent
    plane by load(t) (N, 2-vector, CasADi): its position (m), velocity (m/s), the bristle z (m) and the
    friction force (N) at n_out + 1 times over [0, t_end], integrated by CVODES (rtol 1e-10)."""
    import casadi as ca
    c = params.contact
    F = to_casadi(cm.contact_force(c))
    m = 0.05
    x = ca.SX.sym("x", 7)  # position 2, velocity 2, z 2, time
    fc, dz, _ = F(_loaded(c, fn), 0.0, -x[2:4], x[4:6])  # the phalanx slides over the object at -v
    ode = ca.vertcat(x[2:4], (load(x[6]) + fc[:2]) / m, dz, 1)
    grid = np.linspace(0, t_end, n_out + 1)
    integ = ca.integrator("block", "cvodes", {"x": x, "ode": ode}, 0.0, grid[1:],
                          {"reltol": 1e-10, "abstol": 1e-14, "max_num_steps": 1000000})
    xs = np.hstack([np.zeros((7, 1)), np.asarray(integ(x0=np.zeros(7))["xf"])])
    f_fric = np.hstack([np.asarray(F(_loaded(c, fn), 0.0, -xs[2:4, k], xs[4:6, k])[0])[:2] for k in range(len(grid))])
    return grid, xs[0:2], xs[2:4], xs[4:6], f_fric


def _ramp(t, t_ramp=0.2):
    """0 -> 1 over t_ramp (s) by minimum jerk."""
    import casadi as ca
    s = ca.fmin(t / t_ramp, 1)
    return s ** 3 * (10 - 15 * s + 6 * s ** 2)


@pytest.mark.parametrize("share, bound", [(0.9, 1.05), (0.99, 5.0)])
def test_a_loaded_contact_sticks_below_mu_fn_without_drift(params, share, bound):
    """Stiction on one contact (f_n = 1 N): a constant tangential load at 90 % and 99 % of mu f_n, ramped
    in over 0.2 s, moves the object by its presliding displacement only (the bristle's elastic
    deflection and the plastic share of the transition above breakaway: measured 1.0014 and 4.1 times
    mu f_n / sigma_0, settled within 2 s), and from 2 s to 10 s by less than 1 nm (measured 1e-11 m)."""
    c = params.contact
    fn, u = 1.0, np.array([0.6, 0.8])
    t, p, v, z, f = _block_on_contact(params, fn, lambda s: share * c.friction * fn * _ramp(s) * u, 10.0, 100)
    zss = c.friction * fn / c.bristle_stiffness
    assert np.max(np.linalg.norm(p, axis=0)) <= bound * zss
    assert np.linalg.norm(p[:, -1] - p[:, 20]) < 1e-9, "drift under a constant load"
    assert_rel(f[:, -1], -share * c.friction * fn * u, 1e-6, "the friction balances the load")


def test_a_loaded_contact_does_not_drift_under_vibration(params):
    """A 10 Hz tangential load of 50 % of mu f_n, alone and on a bias of 40 % (peaks at 65 %, below
    breakaway): elastic, the object back at the same place every period to 1 nm over 10 s."""
    import casadi as ca
    c = params.contact
    fn, u = 1.0, np.array([1.0, 0.0])
    for bias, amp in ((0.0, 0.5), (0.4, 0.25)):
        def load(s, bias=bias, amp=amp):
            return c.friction * fn * _ramp(s) * (bias + amp * ca.sin(2 * np.pi * 10 * s)) * u
        t, p, v, z, f = _block_on_contact(params, fn, load, 10.0, 100)  # samples 0.1 s apart: one per period
        assert np.max(np.linalg.norm(p, axis=0)) < c.friction * fn / c.bristle_stiffness
        assert np.max(np.linalg.norm(p[:, 10:] - p[:, 10:11], axis=0)) < 1e-9, f"drift at bias {bias}"


def test_a_loaded_contact_slides_above_mu_fn_at_coulombs_force(params):
    """Just above mu f_n (101 %) the object slides without end; sliding, the friction
    force is within 5 % of mu f_n and opposes the sliding (above 1 cm/s)."""
    c = params.contact
    fn, u = 1.0, np.array([0.6, -0.8])
    t, p, v, z, f = _block_on_contact(params, fn, lambda s: 1.01 * c.friction * fn * _ramp(s) * u, 2.0, 200)
    travel = p.T @ u
    assert travel[-1] > 5e-3, "the object does not slide at 101 % of mu f_n"
    assert np.all(np.diff(travel[100:]) > 0)
    sliding = np.linalg.norm(v, axis=0) > 1e-2
    assert np.count_nonzero(sliding) > 50
    mag = np.linalg.norm(f[:, sliding], axis=0)
    np.testing.assert_allclose(mag, c.friction * fn, rtol=0.05)
    assert np.all(np.sum(f[:, sliding] * v[:, sliding], axis=0) < 0)


def _documented_rate(c, fn, v, z):
    """z' of a closed contact by the law as ``derivations/gripper.md`` writes it (Dupont et al. 2002's alpha
    over the band (1 - beta) z_ss, in 2-D), written again here in NumPy."""
    zz = np.sqrt(z @ z + cm.BRISTLE_TINY ** 2)
    zss = c.friction * fn / c.bristle_stiffness
    zba = c.breakaway * zss
    if zz <= zba:
        alpha = 0.0
    elif zz >= zss:
        alpha = 1.0
    else:
        alpha = 0.5 + 0.5 * np.sin(np.pi * ((zz - zba) / (zss - zba) - 0.5))
    dz_el = v - alpha * max(z @ v, 0.0) / (zz * max(zss, zz)) * z
    return dz_el - c.bristle_relaxation * max(zz - zss, 0.0) / zz * z


@pytest.mark.parametrize("fn", np.geomspace(1e-3, 10.0, 9))
def test_the_friction_law_is_continuous_through_its_band_at_every_load(params, fn):
    """z swept through breakaway and sliding (0.5 to 1.5 z_ss) at normal forces from 1 mN to 10 N: z' is the
    documented law at every point, and continuous at z_ba and z_ss (either side within 1e-9 z_ss: a change
    of 1e-6 of its scale at most). A floor
    on the band's width (1 um, once) widened it below some 28 mN of load, so that alpha jumped to 1 at z_ss
    there (at 6.3 mN, z = 0.99 z_ss: z' 8.86e-4 m/s against the law's 1.27e-5)."""
    c = params.contact
    sf = cm.contact_force(c)
    d = _loaded(c, fn)
    v = np.array([1e-3, 0.0])
    zss = c.friction * fn / c.bristle_stiffness

    def rate(s):
        z = np.array([s * zss, 0.0])
        return np.asarray(evaluate(sf, penetration=d, penetration_rate=0.0, v_t=v, z=z)["dz"]).ravel(), z
    for s in np.linspace(0.5, 1.5, 41):
        dz, z = rate(s)
        np.testing.assert_allclose(dz, _documented_rate(c, fn, v, z), rtol=1e-8, atol=1e-12 * np.abs(v).max())
    for edge in (c.breakaway, 1.0):
        lo, _ = rate(edge * (1 - 1e-9))
        hi, _ = rate(edge * (1 + 1e-9))
        # across 2e-9 z_ss: the law's own slope (the relaxation's r, the band's |v| / width) moves it far less
        assert np.max(np.abs(hi - lo)) < 1e-6 * (np.abs(v).max() + c.bristle_relaxation * zss), (fn, edge, lo, hi)


def test_a_light_contact_follows_the_documented_law():
    """The example that found the floor: d = 1e-5 m (6.3 mN), d' = 0, v_t = (1 mm/s, 0), z = 0.99 z_ss."""
    from flyinghand_sym.params import load_params

    c = load_params().contact
    d = 1e-5
    fn = c.stiffness * d ** c.exponent
    zss = c.friction * fn / c.bristle_stiffness
    z, v = np.array([0.99 * zss, 0.0]), np.array([1e-3, 0.0])
    dz = np.asarray(evaluate(cm.contact_force(c), penetration=d, penetration_rate=0.0, v_t=v, z=z)["dz"]).ravel()
    assert fn == pytest.approx(6.32e-3, rel=1e-2)
    assert dz[0] == pytest.approx(1.27e-5, rel=1e-2) and dz[0] == pytest.approx(_documented_rate(c, fn, v, z)[0])
