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
            f = evaluate(sf, penetration=d, penetration_rate=dd, v_t=rng.normal(0, 1, 2))["f_c"]
            assert np.all(f == 0)
    F = to_casadi(sf)
    d, dd = rng.uniform(-1e-3, 2e-3, 2000), rng.normal(0, 3.0, 2000)
    vt = rng.normal(0, 0.1, (2, 2000))
    fn = np.asarray(F.map(2000)(d, dd, vt)).reshape(3, -1)[2]
    assert np.all(fn >= 0)
    # separating fast enough releases (1 + lambda d' < 0), and the force is the law elsewhere
    c = params.contact
    law = c.stiffness * np.maximum(d, 0) ** c.exponent * (1 + c.damping * dd)
    np.testing.assert_allclose(fn, np.maximum(law, 0), rtol=1e-12, atol=1e-12)


def test_friction_never_exceeds_mu_fn_and_saturates_when_sliding(params, rng):
    sf = cm.contact_force(params.contact)
    mu = params.contact.friction
    for _ in range(200):
        v = rng.normal(0, 10 ** rng.uniform(-5, 0), 2)
        f = evaluate(sf, penetration=rng.uniform(0, 1e-3), penetration_rate=rng.normal(0, 0.1), v_t=v)["f_c"]
        assert np.hypot(f[0], f[1]) <= mu * f[2] * (1 + 1e-12)
        assert np.dot(f[:2], v) >= 0  # drags the object along the finger's sliding
    eps = params.contact.slip_velocity
    for speed, rel in ((0.5, 1e-12), (1e3 * eps, 1e-6)):
        v = speed * np.array([0.6, -0.8])
        f = evaluate(sf, penetration=5e-4, penetration_rate=0.0, v_t=v)["f_c"]
        assert np.hypot(f[0], f[1]) == pytest.approx(mu * f[2] * speed / np.hypot(speed, eps), rel=1e-12)
        assert np.hypot(f[0], f[1]) == pytest.approx(mu * f[2], rel=max(rel, 1e-6) if speed > 100 * eps else 1e-2)


@pytest.mark.parametrize("v_in", [0.05, 0.3, 1.0])
def test_impact_restitution_matches_the_model_prediction(params, v_in):
    """A mass dropped on the contact at v_in leaves at e(v_in) v_in, e from the closed-form relation."""
    sf = cm.contact_force(params.contact)
    F = to_casadi(sf)
    m = 0.05

    def acc(d, dd):
        return -float(np.asarray(F(d, dd, np.zeros(2))).reshape(-1)[2]) / m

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
    sf = cm.grasp_matrix()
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
    G = evaluate(cm.grasp_matrix(), p_c=np.ravel(pts), n_c=np.ravel(nrm))["G"].reshape(6, 21, order="F")
    s = np.linalg.svd(G, compute_uv=False)
    assert np.sum(s > 1e-9 * s[0]) == 6


def test_zero_normal_is_reported(params):
    r = evaluate(cm.grasp_matrix(), p_c=np.zeros(21), n_c=np.r_[np.zeros(3), np.ones(18)])
    assert r["status"][0] == 1
