"""The underactuated gripper's statics against an independent potential-energy evaluation."""

import numpy as np
import pytest

from flyinghand_sym.models.gripper import close_on_object


def _potential(params, q1, q2, tension, c):
    """U = springs - tendon work + Hunt-Crossley contact energy k d^(n+1)/(n+1), finger 1 (NumPy)."""
    g, cp, R = params.gripper, params.contact, params.object.radius
    t = tension / 3
    u, ez = np.array([1.0, 0, 0]), np.array([0, 0, 1.0])
    b = g.finger_base_radius * u
    j = b + g.proximal_length * (np.cos(q1) * ez - np.sin(q1) * u)
    tip = j + g.distal_length * (np.cos(q1 + q2) * ez - np.sin(q1 + q2) * u)
    U = 0.5 * g.proximal_spring * q1 ** 2 + 0.5 * g.distal_spring * q2 ** 2 - t * (g.proximal_pulley * q1 + g.distal_pulley * q2)
    for a, bb in ((b, j), (j, tip)):
        s = np.clip(np.dot(c - a, bb - a) / np.dot(bb - a, bb - a), 0, 1)
        d = R + g.phalanx_radius - np.linalg.norm(c - (a + s * (bb - a)))
        U += cp.stiffness * max(d, 0) ** (cp.exponent + 1) / (cp.exponent + 1)
    return U


def test_free_closing_is_tendon_over_spring(params):
    r = close_on_object(params, 6.0, [0, 0, 1.0])  # object out of reach
    g = params.gripper
    np.testing.assert_allclose(r["q"][:2], [g.proximal_pulley * 2 / g.proximal_spring, g.distal_pulley * 2 / g.distal_spring],
                               rtol=1e-12)
    assert np.all(r["penetration"][:6] < 0)


@pytest.mark.parametrize("tension", [10.0, 20.0])
def test_fingers_stop_on_the_object_in_equilibrium(params, tension):
    c = np.array([0.0, 0.0, params.object.radius])
    r = close_on_object(params, tension, c)
    assert r["converged"]
    # both phalanges of every finger touch the object: the finger wrapped it
    assert np.all(r["penetration"][:6] > 0) and np.all(r["penetration"][:6] < 1e-3)
    # the closed fingers are short of their free closing: the object stopped them
    assert r["q"][0] < r["free_closing"][0]
    # equilibrium: the potential energy (independent NumPy evaluation) is stationary and a minimum
    q = r["q"][:2]
    h = 1e-7
    grad = [(_potential(params, *(q + h * e), tension, c) - _potential(params, *(q - h * e), tension, c)) / (2 * h)
            for e in np.eye(2)]
    scale = params.gripper.proximal_pulley * tension / 3
    assert np.max(np.abs(grad)) < 1e-5 * scale
    h2 = 1e-5

    def U(x):
        return _potential(params, x[0], x[1], tension, c)

    H = np.array([[(U(q + h2 * (ei + ej)) - U(q + h2 * (ei - ej)) - U(q - h2 * (ei - ej)) + U(q - h2 * (ei + ej)))
                   / (4 * h2 * h2) for ej in np.eye(2)] for ei in np.eye(2)])
    assert np.all(np.linalg.eigvalsh(0.5 * (H + H.T)) > 0)
