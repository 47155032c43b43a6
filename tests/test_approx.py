"""The embedded build's polynomial sin/cos: the stated bound holds and is tight, and angles outside the
domain are reported, never silently approximated."""

import numpy as np
import pytest

from flyinghand_sym.models import delta as dm
from flyinghand_sym.numeric.approx import EmbeddedTrig, sincos_poly
from flyinghand_sym.numeric.bridge import evaluate
from flyinghand_sym.symbolic import ANGLE_DOMAIN_STATUS


@pytest.mark.parametrize("h", [0.8, 1.2, 1.6708, 2.2])
def test_bound_holds_on_a_finer_grid_and_is_tight(h):
    p = sincos_poly(h)
    x = np.concatenate([np.linspace(-h, h, 3_000_017), [-h, h]])
    es, ec = np.max(np.abs(p.sin(x) - np.sin(x))), np.max(np.abs(p.cos(x) - np.cos(x)))
    assert es <= p.sin_bound and ec <= p.cos_bound
    assert p.sin_bound < 1.01 * es + 1e-10 and p.cos_bound < 1.01 * ec + 1e-10


def test_default_domain_bound_is_below_float_resolution(params):
    _, lo, hi = dm.angle_domain(params.manipulator)
    p = sincos_poly(max(abs(lo), abs(hi)))
    assert p.sin_bound < 1e-7 and p.cos_bound < 1e-7


def test_embedded_math_in_double_matches_exact_and_flags_the_domain(params, rng):
    d = params.manipulator
    fk = dm.delta_fk(d)
    _, lo, hi = dm.angle_domain(d)
    for _ in range(20):
        th = rng.uniform(d.theta_min, d.theta_max, 3)
        a, b = evaluate(fk, theta=th), evaluate(fk, EmbeddedTrig(), theta=th)
        assert b["status"][0] == a["status"][0] == 0
        assert np.max(np.abs(a["p_e_m"] - b["p_e_m"])) < 2 * d.upper_arm * 1e-7
    for bad in ([hi + 1e-3, 0.2, 0.2], [0.2, lo - 1e-3, 0.2]):
        assert evaluate(fk, EmbeddedTrig(), theta=bad)["status"][0] == ANGLE_DOMAIN_STATUS
        assert evaluate(fk, theta=bad)["status"][0] == 0  # the host build is exact everywhere
