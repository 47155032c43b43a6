"""The underactuated gripper's statics against an independent potential-energy evaluation."""

import numpy as np
import pytest

from flyinghand_sym.numeric.grasp import close_on_object


def _potential(params, q1, q2, tension, c):
    """U = springs - tendon work + Hunt-Crossley contact energy k d^(n+1)/(n+1), finger 1 (NumPy)."""
    g, cp, R = params.gripper, params.contact, params.object.radius
    t = tension / 3
    u, ez = np.array([1.0, 0, 0]), np.array([0, 0, 1.0])
    b = g.finger_base_radius * u
    j = b + g.proximal_length * (np.cos(q1) * ez - np.sin(q1) * u)
    tip = j + g.distal_length * (np.cos(q1 + q2) * ez - np.sin(q1 + q2) * u)
    U = (0.5 * g.proximal_spring * q1 ** 2 + 0.5 * g.distal_spring * q2 ** 2
         - t * (g.proximal_pulley * q1 + g.distal_pulley * q2))
    for a, bb in ((b, j), (j, tip)):
        s = np.clip(np.dot(c - a, bb - a) / np.dot(bb - a, bb - a), 0, 1)
        d = R + g.phalanx_radius - np.linalg.norm(c - (a + s * (bb - a)))
        U += cp.stiffness * max(d, 0) ** (cp.exponent + 1) / (cp.exponent + 1)
    return U


def test_free_closing_is_tendon_over_spring(params):
    r = close_on_object(params, 6.0, [0, 0, 1.0])  # object out of reach
    g = params.gripper
    np.testing.assert_allclose(r["q"][:2], [g.proximal_pulley * 2 / g.proximal_spring,
                                            g.distal_pulley * 2 / g.distal_spring],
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


def test_gripper_dynamics_rest_at_the_closed_grasp(params):
    from flyinghand_sym.models.gripper import gripper_dynamics
    from flyinghand_sym.numeric.bridge import evaluate

    T, c = params.gripper.closing_tension, [0.0, 0.0, params.object.radius]
    r = close_on_object(params, T, c)
    q = r["q"]
    g = params.gripper
    exc = np.mean([g.proximal_pulley * q[2 * k] + g.distal_pulley * q[2 * k + 1] for k in range(3)])
    out = evaluate(gripper_dynamics(params), s=exc + T / g.tendon_stiffness, ds=0.0, q=q, dq=np.zeros(6),
                   tau_m=g.motor_pulley * T, c_o=c, dc_o=np.zeros(3), w_o=np.zeros(3), z=np.zeros(21))
    assert out["tension"][0] == pytest.approx(T)
    assert abs(out["dds"][0]) < 1e-9
    assert np.max(np.abs(out["ddq"])) < 1e-6 * g.proximal_pulley * T / 3 / g.phalanx_inertia
    # a slack tendon never pushes
    out = evaluate(gripper_dynamics(params), s=exc - 0.01, ds=0.0, q=q, dq=np.zeros(6), tau_m=0.0, c_o=[0, 0, 1.0],
                   dc_o=np.zeros(3), w_o=np.zeros(3), z=np.zeros(21))
    assert out["tension"][0] == 0.0


def test_weight_feedforward_through_the_pseudoinverse(params):
    from flyinghand_sym.control.gripper import tendon_feedforward
    from flyinghand_sym.verify.gripper import default_grasp, weight_feedforward

    grasp = default_grasp(params)
    ff = weight_feedforward(params, grasp)
    assert ff["balance_residual"] < 1e-12 and ff["T_ff_N"] >= 0
    # a weight pulling the object out of the hand (along -z_e) needs more tendon tension
    G = grasp["G"]
    w_axial = np.r_[0, 0, -params.payload.object_mass * params.environment.gravity, 0, 0, 0]
    Jc_T = np.eye(6, 21)  # any joint map: f_c = G^+ (-w) must balance the wrench whatever the fingers
    T, f_c = tendon_feedforward(G, Jc_T, np.ones(6), w_axial)
    np.testing.assert_allclose(G @ f_c, -w_axial, atol=1e-12)
    assert np.linalg.norm(f_c) <= np.linalg.norm(np.linalg.lstsq(G, -w_axial, rcond=None)[0]) * (1 + 1e-9)


def test_the_palm_is_a_disc_not_a_plane(params):
    """The palm touches an object over its face (penetration R - c_z, as a plane would) and not one
    beside the hand that crosses its plane, e.g. one falling past it (which once met the palm's infinite
    plane at hundreds of m/s and ended the simulation with NaN); near the rim the contact fades out."""
    from flyinghand_sym.models.gripper import gripper_dynamics
    from flyinghand_sym.numeric.bridge import evaluate

    R, rb = params.object.radius, params.gripper.finger_base_radius
    open_hand = dict(s=0.0, ds=0.0, q=np.zeros(6), dq=np.zeros(6), tau_m=0.0, w_o=np.zeros(3), z=np.zeros(21))

    def palm(c, dc=(0.0, 0.0, 0.0)):
        return evaluate(gripper_dynamics(params), c_o=c, dc_o=list(dc), **open_hand)["penetration"][6]

    assert palm([0.0, 0.0, R - 0.002]) == pytest.approx(0.002, rel=1e-12)
    assert palm([0.5 * rb, 0.0, R - 0.001], (0.0, 0.0, -0.1)) == pytest.approx(0.001, rel=1e-12)
    assert palm([10 * rb, 0.0, 0.0], (0.0, 0.0, -500.0)) < -R  # beside the hand, in the palm's plane
    assert 0 < palm([rb - 1e-4, 0.0, R - 0.002]) < 0.002  # the rim: the contact fades out


def test_a_repeated_closing_is_the_first_one_and_not_shared(params):
    """``close_on_object`` keeps its last answers (a run asks it three times with the same arguments): the
    same arguments give the same closing, each caller its own arrays, and another contact law or object
    place its own closing."""
    import dataclasses

    T, c = params.gripper.closing_tension, [0.0, 0.0, params.object.radius]
    a = close_on_object(params, T, c)
    a["q"][:] = 0.0                                  # a caller that writes into its answer
    b = close_on_object(params, T, np.array(c))
    assert b["converged"] and np.all(b["q"] != 0.0)
    contact = dataclasses.replace(params.contact, stiffness=2 * params.contact.stiffness)
    stiffer = dataclasses.replace(params, contact=contact)
    s = close_on_object(stiffer, T, c)
    assert np.all(s["penetration"][:6] < b["penetration"][:6])    # a stiffer contact: less penetration
    moved = close_on_object(params, T, [0.0, 0.0, 1.01 * params.object.radius])
    assert not np.allclose(moved["q"], b["q"])


def test_the_analysis_per_state_feeds_the_tension_the_firmware_and_the_mission_hold(params):
    """The gripper's per-state table gives the tendon's feed-forward the board holds: 0 open in free flight,
    the closing tension in the dock, the closing tension and the weight's hold in the aerial grasp, the
    firmware's T_CLOSE and T_HOLD (it read 0 N in every state)."""
    from flyinghand_sym.codegen.firmware import firmware_constants
    from flyinghand_sym.verify.gripper import verify_gripper

    c = firmware_constants(params)
    states = verify_gripper(params)["states"]
    got = {k: v["feed_forward_tension_N"] for k, v in states.items()}
    assert got == {"free_flight": 0.0, "dock": c.T_close, "aerial_grasp": c.T_close + c.T_hold}
    assert got["dock"] == params.gripper.closing_tension > 0


@pytest.mark.parametrize("stiffness", [5.0e4, 4.0e5])
def test_the_closing_follows_the_object_on_a_softer_and_a_stiffer_contact(params, stiffness):
    """The quasi-static closing on a 4x softer and a 2x stiffer contact: every phalanx touches the object
    (force closure), as on the default one. On the stiffer contact a continuation step at the default's
    40 steps once leapt through the object to the free closing (11.2 rad): the step is halved where a joint
    would jump more than MAX_JUMP."""
    import dataclasses

    from flyinghand_sym.numeric.grasp import default_grasp
    from flyinghand_sym.verify.gripper import force_closure

    p = dataclasses.replace(params, contact=dataclasses.replace(params.contact, stiffness=stiffness))
    g = default_grasp(p)
    assert g["closing"]["converged"] and g["in_contact"][:6].all()
    assert np.all(np.abs(g["closing"]["q"]) < np.pi / 2)
    assert force_closure(g["G"], g["in_contact"], p.contact.friction)["force_closure"]
