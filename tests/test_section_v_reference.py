"""Section V within tolerance of an independent reference, not only bit for bit.

``tests/test_section_v_bits.py`` pins the bits of the 16 closed loops; a refactor
that moves a last bit fails there without saying whether the result is still right.
Here the same 16 scenarios (sets 1-4 x published/corrected x disturbance none/paper,
built as ``piezoloop reproduce`` builds them) run through ``piezoloop.api.run`` (ode5,
1e-4 s) and through ``tests/reference.py``'s closed loop (the equations written again
in plain Python) stepped by the textbook Runge-Kutta step with the same tableau and step:
the same method on the same equations, so the two may differ by rounding alone. Issue
16's tolerance: the corrected law's ``y`` within 1e-9 µm; the published law's divergence
time within 1 % (Table I set 1 under ode5 leaves the bound at about 0.58 s, set 3 at 44 ms).

The reference is slow (about 50 µs an evaluation), so each loop is compared over its
first 50 ms (500 steps: the transient from rest, where the laws act hardest) and set
1's published law up to its divergence.
"""

import math
import warnings

import numpy as np
import pytest

from piezoloop.api import DIVERGENCE_BOUND, make_scenario, run
from piezoloop.guard import SolverFailureWarning
from piezoloop.integrate import DORMAND_PRINCE

import reference as R

DT = 1e-4
T_SHORT = 0.05
CASES = [(c, s, d) for c in ("corrected", "published") for s in (1, 2, 3, 4)
         for d in ("none", "paper")]


def _reference_run(sc, controller, n_steps, bound=math.inf):
    """(t, y) of the reference loop by the textbook RK step; stops past ``bound``."""
    a, b, c = DORMAND_PRINCE.a, DORMAND_PRINCE.b, DORMAND_PRINCE.c

    def f(t, z):
        return R.closed_loop_rhs(t, z, sc.plant, sc.model, sc.gains, sc.reference,
                                 sc.disturbance, controller)[0]

    z = np.asarray(sc.initial.to_state(), dtype=float)
    ys = [z[0]]
    for k in range(n_steps):
        with np.errstate(over="ignore", invalid="ignore"):   # the step that leaves the bound
            z = R.explicit_rk_step(f, k * DT, z, DT, a, b, c)
        ys.append(z[0])
        if not np.all(np.abs(z) <= bound):
            break
    return np.arange(len(ys)) * DT, np.array(ys)


@pytest.mark.parametrize("controller,set_number,disturbance", CASES)
def test_section_v_loop_equals_the_reference_loop_within_rounding(controller, set_number,
                                                                 disturbance):
    sc = make_scenario(set_number, controller, disturbance, warn=False)
    # a loop that leaves the bound within the short window is judged against the stiff
    # solver over that window alone, which keeps it bounded: a SolverFailureWarning here
    # (over Section V's 10 s the same runs read "loop", as the published law's should)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SolverFailureWarning)
        r = run(sc, t_end=T_SHORT, dt=DT, solver="ode5")
    t_ref, y_ref = _reference_run(sc, controller, int(round(T_SHORT / DT)),
                                  bound=DIVERGENCE_BOUND)
    # the loop moves by over a µm within the window, so the comparison is not vacuous
    assert np.ptp(y_ref) > 1.0
    if r.divergence is None:
        assert t_ref.size == r.t.size, "the reference loop left the bound, ode5's did not"
        np.testing.assert_allclose(r.t, t_ref, rtol=0, atol=1e-12)
        assert np.max(np.abs(r.y - y_ref)) <= 1e-9
    else:
        # set 3's published law leaves the bound at 44 ms under ode5: the reference at the
        # same step leaves it too, at the same time; before that, while |y| is within the
        # stage's 100 µm (the last steps grow tenfold each and amplify rounding as much),
        # the two agree to rounding
        assert controller == "published"
        assert t_ref.size <= r.t.size + 2 and t_ref[-1] == pytest.approx(r.divergence.time_s,
                                                                        rel=0.01)
        n = r.t.size - 1
        within = np.abs(y_ref[:n]) <= 100.0
        assert within.sum() >= 100   # at least the first 10 ms
        assert np.max(np.abs(r.y[:n] - y_ref[:n])[within]) <= 1e-9


def test_published_law_diverges_when_the_reference_loop_does():
    sc = make_scenario(1, "published", "none", warn=False)
    r = run(sc, t_end=10.0, dt=DT, solver="ode5")
    assert r.divergence is not None and r.divergence.kind == "loop"
    t_ref, _ = _reference_run(sc, "published", int(round(1.0 / DT)), bound=DIVERGENCE_BOUND)
    assert t_ref[-1] < 1.0, "the reference loop stayed bounded for 1 s"
    assert r.divergence.time_s == pytest.approx(t_ref[-1], rel=0.01)
