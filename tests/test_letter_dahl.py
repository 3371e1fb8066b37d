"""The Dahl letter (dahl-2023): its blocks against hand-written equations and an independent
solver, exact properties of the Dahl state, and the reproduction against the letter's numbers.

The fast tests run the quick horizon (0-8 s: the initial transient, the first force step
and two velocity reversals); the full 0-30 s comparison and the tolerance study are slow.
"""

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from piezoloop import solvers
from piezoloop.integrate import RODAS5P
from piezoloop.laws.dahl_backstepping import backstepping_u
from piezoloop.laws.dahl_baselines import pid_u, smc_u
from piezoloop.letters import dahl as D
from piezoloop.models.dahl import SCRIPT, dahl_rate, stage_rates, unknown_term
from piezoloop.observers.dahl import observer_rates
from piezoloop.params import PiezoloopError

from cli_helpers import call


# ---- an independent, obvious NumPy right-hand side, written from the MATLAB charts ----
def _reference_rhs(s, t, z, steps):
    """The loop of DhalObserverController.slx, chart by chart, on plain floats."""
    x1, x2, zd, xh1, xh2, dh, w, _J, x1o, x2o, zo = z
    f = s.freq
    x1d, x2d = 80 * math.sin(f * t), 80 * f * math.cos(f * t)
    x2d_dot = -80 * f ** 2 * math.sin(f * t)
    dist = (0.5 * math.exp(-0.08 * (t - 0.03)) * steps[0] + 0.8 * math.exp(-0.05 * (t - 1))
            * steps[1] + 0.56 * math.exp(-0.03 * (t - 1.3)) * steps[2])
    p, m = s.plant, s.model

    def delta(q, v, zz):                        # chart_191
        return -(q.gamma / q.m_p) * np.sign(v) * zz - 100 * (dist + 1) / q.m_p

    A = np.array([[0, 1], [-SCRIPT.k_p / SCRIPT.m_p, -SCRIPT.c_p / SCRIPT.m_p]])
    comp = A @ np.array([xh1, xh2])
    b, pid, smc = s.backstepping, s.pid, s.smc
    d = SCRIPT.d_p / SCRIPT.m_p
    if s.law == D.LAW_BACKSTEPPING:             # chart_136
        u = (1 / d) * (-comp[1] - dh + x2d_dot - (b.k_1 * b.k_2 + 1) * (xh1 - x1d)
                       - (b.k_1 + b.k_2) * (xh2 - x2d))
    elif s.law == D.LAW_PID:                    # chart_97, the commented PID line
        u = (1 / d) * (-pid.k_p * (xh1 - x1d) - pid.k_d * (xh2 - x2d) - pid.k_i * w)
    else:                                       # chart_97, the SMC
        sigma = (xh1 - x1d) + smc.alpha_1 * (xh2 - x2d) + smc.alpha_2 * w
        u = (1 / d) * (-smc.beta * np.sign(sigma) - comp[1] + x2d_dot)
    Delta = delta(p, x2, zd)

    def plant(q, xa, xb, zz, uu, dd):           # chart_53 / chart_118
        Aq = np.array([[0, 1], [-q.k_p / q.m_p, -q.c_p / q.m_p]])
        xdd = Aq @ np.array([xa, xb]) + np.array([0, 1]) * ((q.d_p / q.m_p) * uu + dd)
        return xdd[0], xdd[1], -q.alpha * xb - q.beta * abs(xb) * zz

    o = s.observer
    L = np.array([o.l_1, o.l_2])                # chart_164 and chart_152
    xh_dot = A @ np.array([xh1, xh2]) + np.array([0, 1]) * (d * u + dh) - L * (xh1 - x1)
    ex = xh1 - x1
    dh_dot = -o.l_3 * (ex / (abs(ex) + o.epsilon)) - o.l_4 * dh
    Do = delta(m, x2o, zo) if s.open_loop_own else delta(m, x2, zd)
    eps = math.hypot(x1 - x1d, x2 - x2d)
    return np.array([*plant(p, x1, x2, zd, u, Delta), xh_dot[0], xh_dot[1], dh_dot,
                     xh1 - x1d, eps, *plant(m, x1o, x2o, zo, x1d, Do)])


LOOPS = [D.build(c, law, open_loop_delta=ol) for c in ("nominal", "variations")
         for law in ("proposed", "pid", "smc") for ol in ("closed_loop", "own_states")]


@pytest.mark.parametrize("loop", LOOPS, ids=lambda s: f"law{s.law}-own{s.open_loop_own}-"
                         f"m{s.plant.m_p:.4f}")
def test_the_registered_rhs_is_the_charts_equations(loop):
    rng = np.random.default_rng(18)
    dz = np.empty(11)
    scale = np.array([80, 50, 200, 80, 50, 600, 1, 1, 1, 1, 200])
    for _ in range(20):
        t = rng.uniform(0, 30)
        z = rng.normal(size=11) * scale
        steps = (rng.uniform(size=3) < 0.5).astype(float)
        D._rhs(loop, t, z, steps, dz)
        assert np.allclose(dz, _reference_rhs(loop, t, z, steps), rtol=1e-12, atol=1e-9)


def test_blocks_compiled_equal_their_python_functions():
    rng = np.random.default_rng(7)
    loop = D.build("variations")
    for _ in range(10):
        x1, x2, z, u, F, xh1, xh2, dh, w, xd, xdd, xddd = rng.normal(size=12) * 50
        Delta = unknown_term(loop.plant, x2, z, F)
        assert Delta == unknown_term.py_func(loop.plant, x2, z, F)
        assert stage_rates(loop.plant, x1, x2, z, u, Delta) == \
            stage_rates.py_func(loop.plant, x1, x2, z, u, Delta)
        assert dahl_rate(x2, z, 1e6, 5e3) == dahl_rate.py_func(x2, z, 1e6, 5e3)
        assert observer_rates(loop.observer, x1, xh1, xh2, dh, u) == \
            observer_rates.py_func(loop.observer, x1, xh1, xh2, dh, u)
        assert backstepping_u(loop.backstepping, xh1, xh2, dh, xd, xdd, xddd) == \
            pytest.approx(backstepping_u.py_func(loop.backstepping, xh1, xh2, dh, xd, xdd,
                                                 xddd), rel=1e-14)
        assert pid_u(loop.pid, xh1, xh2, w, xd, xdd) == \
            pytest.approx(pid_u.py_func(loop.pid, xh1, xh2, w, xd, xdd), rel=1e-14)
        assert smc_u(loop.smc, xh1, xh2, w, xd, xdd, xddd) == \
            pytest.approx(smc_u.py_func(loop.smc, xh1, xh2, w, xd, xdd, xddd), rel=1e-14)
    # the NumPy twin of the stage's rates
    x = rng.normal(size=5) * 30
    assert np.allclose(SCRIPT.rates(*x), stage_rates(SCRIPT, *x), rtol=1e-14)


def test_the_backstepping_law_leaves_the_designed_error_dynamics():
    """With u of chart_136 in the observer, x2_hat_dot = x1_d_ddot - (k_1 k_2 + 1) eps_hat
    - (k_1 + k_2) eps_hat_dot - l_2 e1 exactly: the law cancels the nominal model and
    Delta_hat with the right signs and gains (a flipped sign or a wrong gain fails)."""
    rng = np.random.default_rng(3)
    for case in ("nominal", "variations"):
        s = D.build(case)
        g, o = s.backstepping, s.observer
        for _ in range(20):
            x1, xh1, xh2, dh, xd, xdd, xddd = rng.normal(size=7) * [80, 80, 50, 600, 80, 50, 30]
            u = backstepping_u(g, xh1, xh2, dh, xd, xdd, xddd)
            _, xh2_dot, _ = observer_rates(o, x1, xh1, xh2, dh, u)
            want = (xddd - (g.k_1 * g.k_2 + 1) * (xh1 - xd) - (g.k_1 + g.k_2) * (xh2 - xdd)
                    - o.l_2 * (xh1 - x1))
            assert xh2_dot == pytest.approx(want, rel=1e-9, abs=1e-9 * abs(o.l_2 * 80))


def test_the_loop_agrees_with_scipy_on_a_hand_written_rhs():
    """dopri on the registered loop against scipy's Radau on :func:`_reference_rhs`, over
    the first 20 ms (two reversals of sgn(x2)), both at tight tolerances."""
    s = D.build("variations")
    t = np.arange(21) * 1e-3
    x0 = np.array([0.25, 1.0, 2.0])
    z0 = np.concatenate([x0, np.zeros(5), x0])
    Z, Y, acc, rej, status = D.simulate_loop(s, z0, t, np.zeros(3), 1e-10, 1e-10, 0.0, 10 ** 7)
    assert status == 0
    ref = solve_ivp(lambda tt, zz: _reference_rhs(s, tt, zz, np.zeros(3)), (0, t[-1]), z0,
                    method="LSODA", t_eval=t, rtol=1e-10, atol=1e-10)
    assert ref.success
    scale = np.max(np.abs(ref.y.T), axis=0) + 1e-3
    assert np.max(np.abs(Z - ref.y.T) / scale) < 1e-6


@pytest.mark.parametrize("method", ["LSODA", pytest.param("Radau", marks=pytest.mark.slow)])
def test_the_stiff_driver_runs_the_letters_loop_within_its_tolerance(method):
    """The generic Rosenbrock driver (``solvers.rosenbrock``: Rodas5P, the one
    finite-difference Jacobian, the default grid hook) on the registered loop, against
    scipy at 1e-12 on :func:`_reference_rhs` over the first 4 ms (both reversals of
    sgn(x2), at 0.4 and 1.2 ms; Radau takes 8 s there, slow): within its tolerance, closer
    at a tighter one, and its counters are the method's (8 stages of which 7 new
    evaluations, f at the accepted point, n + 1 per Jacobian, one per accepted step)."""
    s = D.build("variations")
    x0 = np.array([0.25, 1.0, 2.0])
    z0 = np.concatenate([x0, np.zeros(5), x0])
    tab = solvers.rosenbrock_tableau(RODAS5P)
    t_end, dt_out = 4e-3, 2e-4
    t_grid = np.arange(21) * dt_out
    ref = solve_ivp(lambda tt, zz: _reference_rhs(s, tt, zz, np.zeros(3)), (0, t_end), z0,
                    method=method, t_eval=t_grid, rtol=1e-12, atol=1e-12)
    assert ref.success
    scale = np.max(np.abs(ref.y.T), axis=0) + 1e-3
    errors = []
    for tol in (1e-7, 1e-10):
        t, Z, Y, counters, status = D.simulate_loop_stiff(s, z0, t_end, dt_out, np.zeros(3),
                                                          tab, tol, tol, t_end, 10 ** 6)
        assert status == solvers.STATUS_OK
        np.testing.assert_allclose(t, t_grid, rtol=0, atol=1e-15)
        errors.append(np.max(np.abs(Z - ref.y.T) / scale))
        accepted, evaluations, rejected, jacobians = counters
        assert jacobians == accepted and rejected < accepted
        assert evaluations == 1 + 7 * (accepted + rejected) + accepted + 12 * jacobians
        # the outputs are those of the loop's update at the step's end: x1_d of a point
        # lies within one step of its own time
        assert np.max(np.abs(Y[:, 3] - 80.0 * np.sin(s.freq * t))) < 80.0 * s.freq * t_end
    assert errors[0] < 1e-4 and errors[1] < 1e-7 and errors[1] < 1e-2 * errors[0]


def test_the_dahl_state_follows_its_exact_solution_and_bound():
    """Along a stretch where x2 > 0, z_dot = -x2 (alpha + beta z), so
    z = -alpha/beta + (z_a + alpha/beta) exp(-beta (x1 - x1_a)) exactly, and |z| never
    exceeds alpha/beta once inside (beta = 121.9874, a non-stiff Dahl state)."""
    s = D.build("nominal", beta_overwrite=False)
    r = D.simulate(s, 2.4, rtol=1e-8, atol=1e-10, dt_out=1e-4)
    seg = r.t >= 0.005
    assert np.all(r.Z[seg, 1] > 0)
    a, b = s.plant.alpha, s.plant.beta
    za, x1a = r.Z[seg, 2][0], r.Z[seg, 0][0]
    exact = -a / b + (za + a / b) * np.exp(-b * (r.Z[seg, 0] - x1a))
    assert np.max(np.abs(r.Z[seg, 2] - exact)) < 1e-6 * a / b
    assert np.max(np.abs(r.Z[:, 2])) <= a / b * (1 + 1e-9)


@pytest.fixture(scope="module")
def quick():
    return D.run(quick=True)


def _row(run_, case, start):
    rows = [r for r in run_.rows if r.case == case and r.quantity.startswith(start)]
    assert len(rows) == 1, (case, start)
    return rows[0]


def test_quick_reproduction_of_the_letters_numbers(quick):
    """Measured on 0-8 s (piezoloop letters --quick); nearly all of the proposed law's
    integral accrues in the first 5 ms, so it is already the letter's 0.25."""
    J = {c: _row(quick, c, "integral").reproduced for c in
         ("nominal/proposed", "nominal/smc", "nominal/pid", "variations/proposed")}
    assert J["nominal/proposed"] == pytest.approx(0.25, rel=0.02)       # measured 0.2503
    assert J["nominal/pid"] == pytest.approx(16.9, rel=0.02)            # measured 16.90
    assert J["nominal/smc"] == pytest.approx(3.0, rel=0.10)             # 3.02, chattering
    assert J["variations/proposed"] == pytest.approx(0.599, rel=0.02)   # measured 0.5993
    assert J["nominal/proposed"] < J["variations/proposed"] < J["nominal/smc"] < J["nominal/pid"]
    peak = _row(quick, "nominal/proposed", "peak norm(eps) in the 0.5 s after the force step at 6")
    assert peak.reproduced == pytest.approx(peak.published, rel=0.03)  # 0.01163 / 0.0117
    rev = _row(quick, "nominal/proposed", "largest peak")
    assert 0.0015 < rev.reproduced < rev.published                    # 0.00175 / about 0.002
    ripple = _row(quick, "variations/proposed", "max norm(eps) away")
    assert ripple.reproduced == pytest.approx(ripple.published, rel=0.06)  # 0.01446 / 0.015
    assert _row(quick, "nominal/proposed", "max norm(eps) for t").reproduced < 0.018
    assert _row(quick, "nominal/proposed", "max norm(eps) away").reproduced < 1e-5


def test_rows_have_the_framework_fields(quick):
    assert quick.name == "dahl-2023" and quick.figures
    for r in quick.rows:
        assert r.letter == "dahl-2023" and r.unit and math.isfinite(r.reproduced)
        assert all(f.startswith("dahl-2023-") for f, _ in quick.figures)


def test_the_observer_converges_on_the_nominal_stage():
    r = D.simulate(D.build("nominal"), 1.0)
    after = r.t >= 0.1
    assert np.max(np.abs(r.Z[after, 0] - r.Z[after, 3])) < 2e-5       # measured 5.2e-6 µm
    assert np.abs(r.Z[0, 0] - r.Z[0, 3]) == 0.25                      # from x_hat(0) = 0


def test_beta_overwrite_sets_the_dahl_bound():
    """D3: the nominal Dahl state saturates at alpha/5000 as shipped, alpha/121.9874 per
    Table I (z reaches its bound within the first millisecond of each stretch)."""
    for flag, beta in ((True, 5000.0), (False, 121.9874)):
        s = D.build("nominal", beta_overwrite=flag)
        assert s.plant.beta == beta and s.model.beta == beta
        r = D.simulate(s, 1.0, rtol=1e-6, atol=1e-9)
        assert r.Z[-1, 2] == pytest.approx(-SCRIPT.alpha / beta, rel=1e-3)
    assert D.build("variations").plant.beta == pytest.approx(121.9874 * 1.4)


def test_switches_change_what_the_supplement_says():
    assert set(D.SWITCHES) == {"nominal_k", "variations_l2", "beta_overwrite",
                               "open_loop_delta", "pid_ki"}
    s, t = D.build("nominal", "pid"), D.build("nominal", "pid", nominal_k="table")
    assert (s.backstepping.k_1, s.backstepping.k_2, s.pid.k_p) == (3000, 1500, 3000 * 1500 + 1)
    assert (t.backstepping.k_1, t.backstepping.k_2, t.pid.k_p, t.pid.k_d) == (25, 14, 351, 39)
    assert s.pid.k_i == pytest.approx(0.01 * s.pid.k_p)
    assert D.build("nominal", pid_ki="table").pid.k_i == pytest.approx(0.001 * 3000)
    assert D.build("variations").observer.l_2 == 7e7
    assert D.build("variations", variations_l2="table").observer.l_2 == 1e3
    # D4: at a state where the two plants' velocities differ in sign, only the open-loop
    # stage's acceleration changes, by (gamma/m_p) (sgn(x2) z - sgn(x2o) zo)
    a, b = D.build("nominal"), D.build("nominal", open_loop_delta="own_states")
    z = np.array([10.0, 20.0, -200.0, 10.0, 20.0, -500.0, 0.0, 0.0, 0.1, -3.0, 150.0])
    da, db = np.empty(11), np.empty(11)
    D._rhs(a, 1.0, z, np.zeros(3), da)
    D._rhs(b, 1.0, z, np.zeros(3), db)
    assert np.array_equal(da[:9], db[:9]) and np.array_equal(da[10:], db[10:])
    g = SCRIPT.gamma / SCRIPT.m_p
    assert db[9] - da[9] == pytest.approx(g * (1.0 * -200.0 - (-1.0) * 150.0), rel=1e-9)


def test_bad_switches_are_refused():
    with pytest.raises(PiezoloopError, match="unknown switch"):
        D.run(quick=True, beta=1)
    with pytest.raises(PiezoloopError, match="nominal_k"):
        D.build("nominal", nominal_k="letter")
    with pytest.raises(PiezoloopError, match="beta_overwrite"):
        D.build("nominal", beta_overwrite="yes")


def test_cli_writes_this_letters_rows_and_figures(capsys, tmp_path, monkeypatch, quick):
    monkeypatch.setattr(D, "run", lambda quick=False: quick_run)
    quick_run = quick
    rc, out, err = call(capsys, "letters", "--out", tmp_path / "o", "--letter", "dahl-2023",
                        "--quick")
    assert rc == 0, err
    rows = json.loads((tmp_path / "o" / "results.json").read_text())
    assert len(rows) == len(quick.rows)
    assert set(rows[0]) >= {"letter", "case", "quantity", "unit", "published", "reproduced"}
    for name, _ in quick.figures:
        assert (tmp_path / "o" / name).stat().st_size > 1000


# ---- the full horizon (PIEZOLOOP_SLOW=1 -m slow) --------------------------------------
@pytest.fixture(scope="module")
def full():
    return D.run()


@pytest.mark.slow
def test_full_reproduction_against_the_letter(full):
    """Measured (0-30 s, rtol 1e-3): 0.2504, 4.28, 61.29, 0.8628; the SMC's is the
    chattering of sgn(sigma) at the solver's step (4.28 to 4.53 with the grid and rtol;
    the supplement's inset reads about 4.4, the issue says about 5)."""
    J = {r.case: r for r in full.rows if r.quantity.startswith("integral")}
    assert J["nominal/proposed"].reproduced == pytest.approx(0.25, rel=0.02)
    assert J["nominal/pid"].reproduced == pytest.approx(60.0, rel=0.05)
    assert J["nominal/smc"].reproduced == pytest.approx(4.4, rel=0.06)
    assert J["variations/proposed"].reproduced == pytest.approx(0.85, rel=0.03)
    for T in D.STEP_TIMES:
        r = _row(full, "nominal/proposed", f"peak norm(eps) in the 0.5 s after the force step "
                 f"at {T:g}")
        assert r.reproduced == pytest.approx(r.published, rel=0.03)
    assert _row(full, "nominal/proposed", "max norm(eps) for t").reproduced < 0.018
    ripple = _row(full, "variations/proposed", "max norm(eps) away")
    assert ripple.reproduced == pytest.approx(0.015, rel=0.06)


@pytest.mark.slow
def test_the_figures_do_not_change_at_rtol_1e6(full):
    """rtol 1e-6 (atol 1e-9) against the shipped 1e-3: the integrals move by under 0.5 %.
    The SMC cannot be run at 1e-6 (its sgn has no zero-crossing detection and the steps
    collapse onto the sliding surface: > 1e8 steps); at 1e-4 it moves by under 6 %."""
    J = {r.case: r.reproduced for r in full.rows if r.quantity.startswith("integral")}
    for case, law in (("nominal", "proposed"), ("nominal", "pid"), ("variations", "proposed")):
        r = D.simulate(D.build(case, law), rtol=1e-6, atol=1e-9)
        assert r.Z[-1, 7] == pytest.approx(J[f"{case}/{law}"], rel=5e-3)
    r = D.simulate(D.build("nominal", "smc"), rtol=1e-4, atol=1e-7)
    assert r.Z[-1, 7] == pytest.approx(J["nominal/smc"], rel=0.06)
