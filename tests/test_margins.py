"""Stability margins and the sampled port's passivity (``verify.loop.stability_margins``, ``port_passivity``,
``verify.passivity.discrete_indices``): against closed forms, against python-control's own LMIs, and against
the sampled loop that ``verify`` checks for stability."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

from flyinghand_sym.control import linear
from flyinghand_sym.verify import passivity
from flyinghand_sym.verify.loop import port_passivity, stability_margins

# the manipulator's axis at the defaults: m = 0.35 kg, w = 20 rad/s, z = 0.7, at 250 Hz with the rate filter
M, W, Z, T, A = 0.35, 20.0, 0.7, 1 / 250, 0.3
K, D = M * W ** 2, 2 * Z * M * W


def test_the_continuous_margins_are_the_closed_form():
    """L = (D s + K) / (m s^2): the gain crossover solves m^2 w^4 = K^2 + D^2 w^2, the phase margin is
    atan(D w_c / K), the phase never reaches -180 deg away from 0 (no gain margin), the delay margin is the
    phase margin over w_c."""
    c = stability_margins(M, K, D, T, A)["continuous"]
    w2 = (D ** 2 + math.sqrt(D ** 4 + 4 * M ** 2 * K ** 2)) / (2 * M ** 2)
    w_c = math.sqrt(w2)
    pm = math.atan(D * w_c / K)
    assert c["gain_crossover_rad_s"] == pytest.approx(w_c, rel=1e-6)
    assert c["phase_margin_deg"] == pytest.approx(math.degrees(pm), rel=1e-6)
    assert c["delay_margin_s"] == pytest.approx(pm / w_c, rel=1e-6)
    assert math.isinf(c["gain_margin"]) and c["phase_crossover_rad_s"] is None


def test_the_sampled_margins_are_of_the_loop_verify_samples():
    """feedback(L(z), 1) has the sampled loop's poles (``control.linear.sampled_loop``, the firmware's law);
    the loop stays stable with its gain 0.98 x the gain margin and not at 1.02 x, and with whole samples of
    extra delay below the delay margin and not above it."""
    L = linear.open_loop(M, K, D, T, A)
    cl = ct.feedback(L, 1)
    ours = np.sort_complex(np.asarray(ct.poles(cl)))
    sd = np.linalg.eigvals(linear.sampled_loop(M, [K], [D], T, rate_filter=A).A)
    sd = np.sort_complex(sd[np.abs(sd) > 1e-9])           # the sampled loop's extra state at z = 0
    np.testing.assert_allclose(ours, sd, atol=1e-9)
    s = stability_margins(M, K, D, T, A)["sampled"]

    def radius(sys):
        return float(np.max(np.abs(ct.poles(ct.feedback(sys, 1)))))
    assert radius(0.98 * s["gain_margin"] * L) < 1 < radius(1.02 * s["gain_margin"] * L)
    n = s["delay_margin_samples"]
    assert 1 < n < 20
    z_inv = ct.tf([1.0], [1.0, 0.0], T)
    assert radius(L * z_inv ** math.floor(n)) < 1 < radius(L * z_inv ** math.ceil(n))
    assert s["phase_margin_deg"] < stability_margins(M, K, D, T, A)["continuous"]["phase_margin_deg"]


def test_the_discrete_indices_of_a_hand_computed_system():
    """G(z) = 1 + 0.5 z^-1: Re G(e^{jw}) = 1 + 0.5 cos w, so nu = 0.5 (at w = pi); Re 1/G = (1 + 0.5 cos w) /
    (1.25 + cos w) falls with cos w, so rho = 2/3 (at w = 0); python-control's LMIs agree."""
    G = ct.ss(ct.tf([1.0, 0.5], [1.0, 0.0], 1.0))
    r = passivity.discrete_indices(G)
    assert r["ifp"] == pytest.approx(0.5, abs=1e-12) and r["ifp_at_rad"] == pytest.approx(math.pi)
    assert r["ofp"] == pytest.approx(2 / 3, rel=1e-9) and r["ofp_at_rad"] < 1e-3
    assert ct.get_input_ff_index(G) == pytest.approx(0.5, abs=1e-6)
    assert ct.get_output_fb_index(G) == pytest.approx(2 / 3, abs=1e-6)
    # a system that is not passive: G(z) = 1 - 1.5 z^-1 has Re G = 1 - 1.5 cos w, down to -0.5 at w = 0
    assert passivity.discrete_indices(ct.ss(ct.tf([1.0, -1.5], [1.0, 0.0], 1.0)))["ifp"] == pytest.approx(-0.5)
    with pytest.raises(ValueError, match="stable"):
        passivity.discrete_indices(ct.ss(ct.tf([1.0], [1.0, -1.5], 1.0)))


@pytest.mark.slow
def test_the_sampled_port_is_passive_with_its_shortage_of_damping_and_not_below_it():
    """The manipulator's sampled port (the firmware's law at 250 Hz) is not passive on its own (OFP < 0,
    also as T falls: a sampled spring-damper needs physical damping); with physical damping 1 % above its
    shortage it is passive at T, 1 % below it is not; the largest passive sample time then lies between T and
    the largest stable one. Its OFP is the least real part of 1 / G on the unit circle as python-control's
    own frequency response gives it."""
    p = port_passivity(M, K, D, T, A)
    assert p["ofp"] < 0 and p["ofp_small_T"] < 0 and not p["passive"] and p["max_passive_sample_time_s"] is None
    short = -p["ofp"]
    above = port_passivity(M, K, D, T, A, port_damping=1.01 * short)
    below = port_passivity(M, K, D, T, A, port_damping=0.99 * short)
    assert above["passive"] and not below["passive"]
    assert T <= above["max_passive_sample_time_s"] < linear.max_stable_sample_time(M, [K], [D], rate_filter=A)
    G = linear.sampled_port(M, [K], [D], T, A)
    w = np.linspace(1e-3, np.pi - 1e-3, 20001) / T
    mag, phase, _ = ct.frequency_response(G, w)
    Z_re = np.cos(-phase) / mag
    assert p["ofp"] == pytest.approx(float(np.min(Z_re)), rel=1e-4)
