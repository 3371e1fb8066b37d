"""The hand's approach and first contact within tolerance of an independent reference (issue 16).

``tests/test_hand.py`` pins the hand's metrics and compares it with the single-finger law
bit for bit; here the continuous hand (``pl.hand.grasp()``'s defaults: three fingers of
set 1 scaled 0.9/1.0/1.1, gaps 20/30/40 µm, k_ob = 1/3.738 mN/µm, c_ob = 1e-3 mN s/µm,
s_a = 1.3 µm/mN, a free massless object, 5 nm noise, dt = 1e-4 s) runs against
``tests/reference.py``'s ``hand_approach_rhs``: the stages (1a)-(1b), the observers (4), the
contact (H1), (H3)-(H4), the object (H6), the approach generator of docs/hand.md 3.1 and the
corrected law (C3)-(C5), written again from docs/hand.md and docs/corrected-law.md.

Covered: the approach from rest and the first contact, up to the first detection (43.5 ms,
the contact at 43.4 ms). Not covered: what follows a detection (the force estimate of
section 2, the force regulation and ramp of 3.3, the centring of 3.5): from the first
detection the reference stops.

Two references: (a) the same fixed Dormand-Prince step as the library (the textbook step of
``reference.explicit_rk_step``), the noise the documented seeded draw
(``default_rng(seed).standard_normal((n + 1, 3)) * noise_um``, held over each step): the two
agree to rounding, 1e-9 µm and 1e-9 mN; (b) ``solve_ivp`` (DOP853, rtol 1e-13, steps <= 1e-4 s) without
noise: the library's step error, about 4e-12 µm in free motion and 7e-5 µm / 6e-5 mN from
the step in which the contact starts (the kink of F = max(0, ...) inside a step), falling
with dt.
"""

import types

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import piezoloop as pl
from piezoloop.integrate import DORMAND_PRINCE

import reference as R


def _args(r):
    s = r.settings
    ns = lambda d: types.SimpleNamespace(**d)   # noqa: E731
    assert s["approach_speed_um_per_s"] == [500.0] * 3 and s["object_mass"] == 0.0
    return ([ns(f) for f in s["fingers"]], [ns(f) for f in s["models"]], pl.Gains(),
            s["gaps_um"], s["object_stiffness_mN_per_um"], s["object_damping"],
            s["actuator_compliance_um_per_mN"], s["support_damping"], 500.0, 300.0)


def _first_detection_step(r):
    t_det = min(v for v in r.metrics["contact_detected_s"] if v is not None)
    return int(round(t_det / r.settings["dt"]))


def test_hand_approach_and_contact_equal_the_reference_step_for_step():
    r = pl.hand.grasp(t_end=0.05)
    args, dt, noise_um = _args(r), r.settings["dt"], r.settings["noise_um"]
    assert noise_um > 0
    k_det = _first_detection_step(r)
    noise = (np.random.default_rng(r.settings["seed"]).standard_normal((r.t.size, 3))
             * noise_um)
    z = np.zeros(29)
    y, F = [], []
    for k in range(k_det + 1):
        _, yk, Fk = R.hand_approach_rhs(k * dt, z, *args, noise[k])
        y.append(yk)
        F.append(Fk)
        z = R.explicit_rk_step(lambda t, zz: R.hand_approach_rhs(t, zz, *args, noise[k])[0],
                               k * dt, z, dt, DORMAND_PRINCE.a, DORMAND_PRINCE.b,
                               DORMAND_PRINCE.c)
    y, F = np.array(y), np.array(F)
    # the window holds the approach (20 µm and more) and the first contact's force
    assert np.ptp(y[:, 0]) > 15.0 and F[-1, 0] > 0.02 and F[-2, 0] > 0.0
    np.testing.assert_allclose(r.y[:k_det + 1], y, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.force[:k_det + 1], F, rtol=0, atol=1e-9)


def _gap_to_fine(dt):
    """(free-motion gap µm, contact gap µm, contact gap mN) of the noise-free hand at step dt
    against solve_ivp, over the records up to the first detection."""
    r = pl.hand.grasp(t_end=0.045, noise_um=0.0, dt=dt)
    args = _args(r)
    k_det = _first_detection_step(r)
    t = r.t[:k_det + 1]
    sol = solve_ivp(lambda tt, zz: R.hand_approach_rhs(tt, zz, *args, np.zeros(3))[0],
                    (0.0, t[-1]), np.zeros(29), method="DOP853", rtol=1e-13, atol=1e-14,
                    t_eval=t, max_step=1e-4)    # dense output over at most one step
    out = [R.hand_approach_rhs(tt, zz, *args, np.zeros(3)) for tt, zz in zip(t, sol.y.T)]
    y = np.array([o[1] for o in out])
    F = np.array([o[2] for o in out])
    free = F[:, 0] == 0.0
    gap_y = np.abs(r.y[:k_det + 1] - y).max(axis=1)
    gap_F = np.abs(r.force[:k_det + 1] - F).max(axis=1)
    assert (~free).sum() >= 1
    return gap_y[free].max(), gap_y[~free].max(), gap_F[~free].max()


def test_hand_approach_is_within_its_step_error_of_the_fine_reference():
    free, contact_um, contact_mN = _gap_to_fine(1e-4)
    assert free <= 1e-9
    assert contact_um <= 2e-4 and contact_mN <= 2e-4       # the stated tolerance
    _, contact_um_half, contact_mN_half = _gap_to_fine(5e-5)
    assert contact_um_half < 0.5 * contact_um and contact_mN_half < 0.5 * contact_mN
