"""control.py: the input gains the published proof relies on, evaluated for real."""

import numpy as np
import pytest

from piezoloop import TABLE_I, simulate
from piezoloop import _kernels as K
from piezoloop.control import (
    assumption4_ratio, input_gain_dv_du, published_assumed_gain, published_failure_evidence,
    published_true_gain,
)


@pytest.mark.parametrize("set_number", [1, 2, 3])
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_input_gain_is_the_slope_of_v_along_a_branch(set_number, direction):
    """dv/du of v = d_p u - h, from a slow monotone ramp through the compiled (1a)."""
    p = TABLE_I[set_number]
    t = np.linspace(0.0, 1.0, 20001)
    u = direction * 40.0 * t
    x, h = np.empty_like(t), np.empty_like(t)
    assert K.plant_response(t, u, p.record(), 0.0, 0.0, 2, x, h) == len(t)
    v = p.d_p * u - h
    slope = np.gradient(v, u)
    u_dot = np.full_like(t, direction)
    np.testing.assert_allclose(slope[1:-1], input_gain_dv_du(p, h, u_dot)[1:-1], rtol=1e-5,
                               atol=1e-7)
    np.testing.assert_array_equal(published_true_gain(p, h, u_dot),
                                  -input_gain_dv_du(p, h, u_dot))


def test_published_law_meets_the_opposite_gain_of_its_proof():
    r = simulate(set=1, controller="published", t_end=1.0, warn=False)
    assert r.diverged
    ev = published_failure_evidence(r)
    # the proof needs A_bw - G_bw |h| > 0; the true gain has the other sign throughout
    assert ev["assumed_gain_min"] > 0.0 > ev["true_gain_max"]
    # Assumption 4 would need |h_d_dot| <= c_2 |e| with c_2 < k_2 = 15
    assert ev["assumption4_ratio_first_100ms"] > 15.0
    assert published_assumed_gain(TABLE_I[1], np.array([0.0]))[0] == TABLE_I[1].A_bw


def test_assumption4_ratio_of_an_exact_signal():
    t = np.linspace(0.0, 1.0, 1001)
    h_d = np.sin(t)
    h = h_d + 2.0  # e = 2, h_d_dot = cos t <= 1
    assert assumption4_ratio(t, h, h_d) == pytest.approx(0.5, rel=1e-6)
    assert assumption4_ratio(t, h_d, h_d) is None
