"""The finite-time letter (Flores & Rakotondrabe, L-CSS 2023) reproduced from completo.slx.

Three kinds of checks: the blocks against the MATLAB charts written out here in NumPy
(``chart_*`` below, verbatim but for names), the loop against independent integrations
(scipy's solve_ivp on a hand-written right-hand side; a plain Python ode5 with its own
Derivative block), and the reproduction against the numbers of the issue, asserting what
was measured (docs/letters.md, the finite-time letter has the table and the command).
"""

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from piezoloop import solvers
from piezoloop.laws import finite_time as LW
from piezoloop.letters import finite_time as F
from piezoloop.observers import finite_time as OB

from cli_helpers import assert_one_error_line, call

# params_completo.m, verbatim
tau = 0.001
a, b = -1 / tau, 1 / tau
A_h, k = 0.40648, 1.0773
betas = (0.0032, 0.0035, -0.0010, -0.0003, -0.0002, 0.0004)
Phi_sum_abs = sum(abs(x) for x in betas)
Phi_sum_abs_ESTIMATED = Phi_sum_abs + 0.1 * Phi_sum_abs
kx1, kx2, L_ij, M_ij, k1 = 800.0, 200.0, 450.0, 500.0, 20.0
a_sat = math.pi / (2 * (M_ij - L_ij))
k1_o, k2_o, mu1, mu2, q = 500.0, 200.0, 0.2, 1.2, 1.0
alpha, freq = 80.0, 2 * math.pi / 10
PK = F.make_loop().pk


def chart_sys(z, udot, u):                              # chart_99 sistema
    x, h = z
    s = np.sign
    Phi = (betas[0] * s(udot * h) + betas[1] * s(udot * u) + betas[2] * s(u * h)
           + betas[3] * s(udot) + betas[4] * s(h) + betas[5] * s(u))
    return np.array([a * x + b * k * u - b * h, udot * (A_h - abs(h) * Phi)])


def chart_dist(t):                                      # chart_45 disturbances
    return np.array([-3 - 10 * math.cos(0.2 * t + 10), 8 * math.sin(t)])


def chart_obs(zhat, x, udot, u, Phi_est=Phi_sum_abs_ESTIMATED, k1o=k1_o):   # chart_52
    xhat, hhat = zhat
    gx = np.array([a * xhat + b * k * u - b * hhat, udot * (A_h - abs(hhat) * Phi_est)])
    e1 = xhat - x
    phi1 = mu1 * abs(e1) ** 0.5 * np.sign(e1) + mu2 * abs(e1) ** q * np.sign(e1)
    phi2 = ((mu1 / 2) * abs(e1) ** -0.5 + mu2 * q * abs(e1) ** (q - 1)) * phi1
    return gx - np.array([-k1o * phi1, -k2_o * phi2])


def chart_hd(u, x, xr, xr_dot, sat=math.tanh, kx2_=kx2, sign=1.0):   # chart_72 hd control
    ex = x - xr
    s = kx1 * ex
    if s > L_ij:
        sigma = sat(a_sat * (s - L_ij)) / a_sat + L_ij
    elif abs(s) <= L_ij:
        sigma = s
    elif s < -L_ij:
        sigma = sat(a_sat * (s + L_ij)) / a_sat - L_ij
    else:
        sigma = 0
    # sign = +1 is the chart; -1 the switch outer_sign
    return (1 / b) * (-sign * sigma - sign * kx2_ * np.sign(ex) + a * (ex + xr) + b * k * u
                      - xr_dot)


def chart_control(hhat, hd, hd_dot, k1_=k1):             # chart_32 Control
    eh = hhat - hd
    return (-k1_ * np.sign(eh) + hd_dot) / (A_h - Phi_sum_abs * abs(eh + hd))


def _states(n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-60, 60, (n, 6)) * np.array([1, 1, 1, 1, 1, 500.0])


# --- blocks against the charts --------------------------------------------------------------

def test_observer_block_is_the_chart(kernel):
    o = OB.FiniteTimeObserver()
    rate = kernel(OB.finite_time_observer_rate)
    for x_hat, h_hat, y, u, _, u_dot in _states(200, 1):
        got = rate(o, PK, x_hat, h_hat, y, u, u_dot)
        assert np.allclose(got, chart_obs((x_hat, h_hat), y, u_dot, u), rtol=1e-12, atol=1e-9)
    # e_1 = 0: MATLAB's product form is NaN there, the expanded phi_2 its limit mu_1^2/2 sgn = 0
    assert np.isfinite(rate(o, PK, 1.0, 2.0, 1.0, 3.0, 4.0)).all()
    assert OB.correction_terms(0.0, mu1, mu2, q) == (0.0, 0.0)


def test_phi_2_is_the_derivative_of_phi_1_times_phi_1():
    """phi_2 = phi_1'(e) phi_1(e) (the observer's design), by central differences, for p != 1."""
    for p in (0.75, 1.0, 1.5):
        for e in (-2.0, -0.3, 0.01, 0.7, 3.0):
            d = 1e-6 * max(1.0, abs(e))
            f = lambda v: OB.correction_terms(v, mu1, mu2, p)[0]     # noqa: E731
            phi_1, phi_2 = OB.correction_terms(e, mu1, mu2, p)
            assert phi_2 == pytest.approx((f(e + d) - f(e - d)) / (2 * d) * phi_1, rel=1e-6)


@pytest.mark.parametrize("kind, sat, sign", [(LW.SAT_TANH, math.tanh, 1.0),
                                             (LW.SAT_ATAN, math.atan, 1.0),
                                             (LW.SAT_TANH, math.tanh, -1.0)])
def test_virtual_control_and_law_are_the_charts(kernel, kind, sat, sign):
    g = LW.FiniteTimeGains(saturation=kind, outer_sign=sign)
    vc, law = kernel(LW.virtual_control), kernel(LW.finite_time_law)
    rng = np.random.default_rng(2)
    for _ in range(300):
        y, u, x_r, x_r_dot, h_hat, h_d_dot = rng.uniform(-3, 3, 6) * (1, 40, 40, 50, 20, 40)
        h_d, d_y, d_u, d_xr, d_xr_dot = vc(g, PK, y, u, x_r, x_r_dot)
        assert h_d == pytest.approx(chart_hd(u, y, x_r, x_r_dot, sat, sign=sign), rel=1e-12,
                                    abs=1e-12)
        # the partials, by central differences of the chart (away from the sign's jump)
        if abs(y - x_r) > 1e-3:
            for i, dv in enumerate((d_y, d_u, d_xr, d_xr_dot)):
                args = [u, y, x_r, x_r_dot]
                j = (1, 0, 2, 3)[i]
                hi, lo = list(args), list(args)
                hi[j] += 1e-6
                lo[j] -= 1e-6
                fd = (chart_hd(*hi, sat, sign=sign) - chart_hd(*lo, sat, sign=sign)) / 2e-6
                assert dv == pytest.approx(fd, rel=1e-5, abs=1e-6)
        u_dot, e_h, den, num = law(g, PK, h_hat, h_d, h_d_dot)
        assert u_dot == pytest.approx(chart_control(h_hat, h_d, h_d_dot), rel=1e-12)
        assert den == pytest.approx(A_h - Phi_sum_abs * abs(h_hat), rel=1e-12)
        assert num == pytest.approx(u_dot * den, rel=1e-12)
    # the saturation's ceilings: L + 1/a with tanh (481.8), M with atan (500)
    top = LW.smooth_saturation(1e9, L_ij, M_ij, kind)[0]
    assert top == pytest.approx(L_ij + 1 / a_sat if kind == LW.SAT_TANH else M_ij, rel=1e-6)


def test_derivative_block_is_the_quotient_from_the_newest_earlier_major_step():
    """v = t^2 stored at 0 and 0.1: the quotient to t is (t^2 - T^2)/(t - T) = t + T exactly."""
    mem = np.array([math.inf, 0.0, math.inf, 0.0])
    out = F.derivative_block_output
    assert out(mem, 0.0, 0.0) == 0.0                  # no step stored: the initial 0
    F.derivative_block_update(mem, 0.0, 0.0)
    assert out(mem, 0.0, 0.0) == 0.0                  # one stored, at t itself
    assert out(mem, 0.05, 0.05 ** 2) == pytest.approx(0.05)
    F.derivative_block_update(mem, 0.1, 0.01)
    assert out(mem, 0.1, 0.01) == pytest.approx(0.1)   # at a stored time: the older bank
    assert out(mem, 0.15, 0.15 ** 2) == pytest.approx(0.25)
    F.derivative_block_update(mem, 0.2, 0.04)          # replaces the older bank (t = 0)
    assert sorted(mem[[0, 2]]) == [0.1, 0.2]
    assert out(mem, 0.3, 0.09) == pytest.approx(0.5)


# --- the loop against independent integrations --------------------------------------------

def test_open_loop_states_match_solve_ivp_of_the_chart():
    """x_ol, h_ol (u = x_r) against scipy's DOP853 on chart_sys + chart_dist, 0.01-2 s
    (no sign change of u or u_dot inside: the right-hand side is smooth there). Both start
    from ode5's state at 0.01 s: at t = 0 itself sgn(u) = 0, which ode5's first stage (and
    Simulink's) weighs over b_1 dt, a 4.5e-6 µm offset that is not an integration error."""
    T, Z, Y, st = F.simulate(F.make_loop(), t_end=2.0, every=100)
    assert st == solvers.STATUS_OK

    def f(t, z):
        return chart_sys(z, freq * alpha * math.cos(freq * t), alpha * math.sin(freq * t)) \
            + chart_dist(t)

    ref = solve_ivp(f, (T[1], 2.0), Z[1, F.Z_X_OL:], method="DOP853", t_eval=T[1:],
                    rtol=1e-11, atol=1e-10)
    assert np.max(np.abs(Z[1:, F.Z_X_OL:] - ref.y.T)) < 1e-8


def test_smooth_closed_loop_matches_solve_ivp_of_the_charts():
    """With the sign terms off (k_h = k_x2 = 0, mu_1 = 0: every right-hand side smooth) and
    h_d_dot by the chain rule, the closed loop against DOP853 on the charts, where the
    algebraic loop is solved by scipy's brentq on the chart's own law. Both start from
    ode5's first step (sgn(u) = 0 at u(0) = 0 jumps once, as in the open-loop test)."""
    from scipy.optimize import brentq

    base = F.make_loop(h_d_dot="analytic")
    loop = base._replace(law=base.law._replace(k_h=0.0, k_x2=0.0),
                         observer=base.observer._replace(mu_1=0.0))
    t_end = 0.004
    # dt = 1e-6: the saturation's slope goes from 0.01 to 0.8 within 0.1 ms as s leaves
    # (L_1, inf) near t = 2.3 ms, which ode5 at the shipped 1e-4 s follows only to 1e-3 µm
    T, Z, Y, st = F.simulate(loop, t_end=t_end, dt=1e-6, every=100)

    def f(t, z):
        x, h, xh, hh, u = z[:5]
        d = chart_dist(t)
        x_dot = a * x + b * k * u - b * h + d[0]

        def hd_at(tt, xx, uu):
            return chart_hd(uu, xx, alpha * math.sin(freq * tt),
                            freq * alpha * math.cos(freq * tt), kx2_=0.0)
        eps = 1e-7
        # d h_d / dt at fixed u: the chain rule's part without u_dot
        c = (hd_at(t + eps, x + eps * x_dot, u) - hd_at(t - eps, x - eps * x_dot, u)) / (2 * eps)
        hd = hd_at(t, x, u)

        def residual(ud):       # u_dot = chart law(h_d_dot = c + d h_d/du u_dot)
            return ud - chart_control(hh, hd, c + k * ud, k1_=0.0)
        ud = brentq(residual, -1e7, 1e7, xtol=1e-12)
        zh = chart_obs_mu(xh, hh, x, ud, u)
        return np.concatenate([chart_sys((x, h), ud, u) + d, zh, [ud]])

    def chart_obs_mu(xh, hh, x, ud, u):   # chart_52 with mu1 = 0
        e1 = xh - x
        gx = np.array([a * xh + b * k * u - b * hh, ud * (A_h - abs(hh) * Phi_sum_abs_ESTIMATED)])
        phi1 = mu2 * abs(e1) ** q * np.sign(e1)
        phi2 = (mu2 * q * abs(e1) ** (q - 1)) * phi1
        return gx + np.array([k1_o * phi1, k2_o * phi2])

    ref = solve_ivp(f, (T[1], t_end), Z[1, :5], method="DOP853", t_eval=T[1:],
                    rtol=1e-10, atol=1e-10)
    assert ref.success
    err = np.abs(Z[1:, :5] - ref.y.T)
    assert np.max(err) < 1e-6          # measured 1.1e-7 µm (1e-3 µm at dt = 1e-4)


def test_shipped_loop_matches_a_python_ode5_with_its_own_derivative_block():
    """200 steps of the shipped loop against a plain Python ode5 on the charts, whose
    Derivative block keeps (t, h_d) of the last two major steps in a list."""
    n, dt = 200, F.DT
    T, Z, Y, st = F.simulate(F.make_loop(), t_end=n * dt)
    A, Bt, C = (np.asarray(v) for v in solvers.ODE5)
    banks = []                                   # [(t, h_d)] of the major steps, newest last

    def deriv(t, v):
        earlier = [(tt, vv) for tt, vv in banks[-2:] if tt < t]
        if not earlier:
            return 0.0
        tt, vv = earlier[-1]
        return (v - vv) / (t - tt)

    def f(t, z):
        x, h, xh, hh, u = z[:5]
        xr, xr_dot = alpha * math.sin(freq * t), freq * alpha * math.cos(freq * t)
        hd = chart_hd(u, x, xr, xr_dot)
        ud = chart_control(hh, hd, min(max(deriv(t, hd), -40.0), 40.0))
        d = chart_dist(t)
        return np.concatenate([chart_sys((x, h), ud, u) + d, chart_obs((xh, hh), x, ud, u),
                               [ud]]), hd

    z = np.array(F.Z0[:5])
    out = [z.copy()]
    for i in range(n):
        t = i * dt
        if i == 0:
            banks.append((0.0, f(0.0, z)[1]))
        K = np.zeros((Bt.size, 5))
        for s in range(Bt.size):
            K[s] = f(t + C[s] * dt, z + dt * (A[s, :s] @ K[:s]))[0]
        z = z + dt * (Bt @ K)
        banks.append(((i + 1) * dt, f((i + 1) * dt, z)[1]))
        out.append(z.copy())
    assert np.max(np.abs(Z[:, :5] - np.array(out))) < 1e-8
    # and the recorded block output is the backward quotient of the recorded h_d
    raw = Y[:, F.O_H_D_DOT_RAW]
    assert raw[0] == 0.0
    assert np.allclose(raw[1:], np.diff(Y[:, F.O_H_D]) / dt, rtol=1e-9, atol=1e-6)


# --- the reproduction ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def quick():
    r = F.run(quick=True)
    return {(row.case, row.quantity): row for row in r.rows}, r


def _m(loop):
    return F.metrics(*F.simulate(loop))


def test_shipped_loop_reproduces_figs_1_and_2(quick):
    rows, r = quick
    got = {q: row.reproduced for (case, q), row in rows.items() if case == "as shipped"}
    assert got["tracking within 10 µm until"] == pytest.approx(15.0)     # stable over 15 s
    assert got["max abs(x - x_r) after 1 s"] < 1.0                          # measured 0.87
    # the observer's errors after 0.05 s: within the letter's 4 µm (measured 1.35, 1.64)
    assert got["max abs(x_hat - x) after 0.05 s"] < 2.0
    assert got["max abs(h_hat - h) after 0.05 s"] < 2.0
    # |u| peaks at 84.1 V (t = 2.23 s), above the 80 V the issue reads off Fig. 2: the
    # disturbances' share (without them 79.96 V, test below)
    assert 83.5 < got["max abs(u)"] < 84.7
    # the denominator's zero |h_hat| = 47.27 µm is approached (45.8 µm), not crossed
    assert 44.5 < got["max abs(h_hat)"] < F.H_HAT_ZERO_DEN
    assert 0.0 < got["min of A_bw - Phi abs(h_hat)"] < 0.03
    # the law runs as a relay: the Derivative block's quotient is clipped at +-40 almost
    # always (measured 99.4 % of the major steps)
    assert 0.98 < got["share of major steps with h_d_dot clipped"] < 1.0
    assert rows[("as shipped", "max abs(x_hat - x) after 0.05 s")].published == 4.0
    assert [f for f, _ in r.figures][0].startswith(F.NAME)


def test_f5_the_shipped_x_hat_sign_chatters_more_but_converges(quick):
    """Open check F5: +k1_o phi_1 (shipped) is positive feedback near e_1 = 0, held to a band
    by a = -1000 (|e_1| ~ (k1_o mu_1 / 1000)^2 = 0.01 µm); the -1 sign halves the rms."""
    rows, _ = quick
    shipped = rows[("as shipped", "rms(x_hat - x) after 1 s")].reproduced
    flipped = rows[("F5 x_hat sign -1", "rms(x_hat - x) after 1 s")].reproduced
    assert 0.05 < shipped < 0.09 and 0.02 < flipped < 0.04
    assert rows[("F5 x_hat sign -1", "tracking within 10 µm until")].reproduced == \
        pytest.approx(15.0)


def test_the_figures_do_not_hinge_on_the_blocks_minor_step_output():
    """The Derivative block's output held over ode5's stages (h_d_dot="held") instead of
    re-evaluated at each stage: the same figures at 1e-4 s (measured 84.38 V, 1.33 and
    1.53 µm, 0.88 µm against 84.08, 1.35, 1.64, 0.87 as shipped)."""
    m = _m(F.make_loop(h_d_dot="held"))
    assert m["t_stable_s"] == pytest.approx(15.0) and 83.5 < m["max_abs_u_V"] < 85.0
    assert m["max_abs_observer_error_x_um"] < 2.0 and m["max_abs_observer_error_h_um"] < 2.0
    assert m["max_abs_error_um"] < 1.0


def test_a_wrong_sign_or_gain_loses_the_loop():
    base = F.make_loop()
    for loop in (base._replace(law=base.law._replace(k_h=-20.0)),
                 base._replace(law=base.law._replace(k_x2=-200.0)),
                 base._replace(law=base.law._replace(k_x1=400.0)),
                 base._replace(observer=base.observer._replace(l_1=250.0))):
        m = _m(loop)
        assert m["t_stable_s"] < 10.0 and m["max_abs_error_um"] > 40.0


def test_f1_the_supplements_bound_in_the_law_crosses_the_denominators_zero():
    """Open check: with Phi = 0.0095 in the law the zero moves to 42.8 µm, |h_hat| passes it
    near t = 8.9 s, u_dot changes sign and tracking is lost; in the observer it is harmless."""
    m = _m(F.make_loop(phi_law=0.0095))
    assert m["min_denominator_um_per_V"] < 0.0 and m["max_abs_h_hat_um"] > 0.40648 / 0.0095
    assert 8.5 < m["t_stable_s"] < 9.3
    m = _m(F.make_loop(phi_observer=0.0095))
    assert m["t_stable_s"] == pytest.approx(15.0) and m["min_denominator_um_per_V"] > 0.0


def test_without_disturbances_u_stays_within_80_V():
    m = _m(F.make_loop(disturbances=0.0))
    assert m["max_abs_u_V"] < 80.0 and m["max_abs_error_um"] < 0.1


def test_unknown_switch_and_bad_values_are_refused():
    from piezoloop.params import PiezoloopError
    with pytest.raises(PiezoloopError, match="unknown switch"):
        F.run(quick=True, h_d_sign=1)
    with pytest.raises(PiezoloopError, match="saturation"):
        F.make_loop(saturation="sine")
    with pytest.raises(PiezoloopError, match="observer_x_sign"):
        F.make_loop(observer_x_sign=0.5)


def test_cli_refuses_an_unknown_letter_in_one_line(tmp_path, capsys):
    rc, out, err = call(capsys, "letters", "--out", tmp_path / "p", "--letter", "no-such")
    assert_one_error_line(rc, out, err)
    assert not (tmp_path / "p").exists()


@pytest.mark.slow
def test_cli_writes_rows_beside_the_published_numbers(tmp_path, capsys):
    rc, out, err = call(capsys, "letters", "--out", tmp_path / "o", "--letter", F.NAME,
                        "--quick")
    assert rc == 0, err
    rows = json.loads((tmp_path / "o" / "results.json").read_text())
    assert {tuple(sorted(r)) for r in rows} == {("case", "letter", "note", "published",
                                                  "quantity", "reproduced", "unit")}
    pub = {r["quantity"]: r["published"] for r in rows if r["case"] == "as shipped"}
    assert pub["max abs(u)"] == 80.0 and pub["max abs(x - x_r) after 1 s"] is None
    assert (tmp_path / "o" / f"{F.NAME}_fig1_observer_and_states.png").stat().st_size > 1000


# --- the full switch study ---------------------------------------------------------------

@pytest.mark.slow
def test_full_run_switch_study():
    r = F.run()
    got = {(row.case, row.quantity): row.reproduced for row in r.rows}
    until = "tracking within 10 µm until"
    assert got[("as shipped", until)] == pytest.approx(15.0)
    for case in ("F3 atan saturation", "F1 both bounds 0.0095"):
        assert 8.5 < got[(case, until)] < 9.5            # the denominator crossed near 9 s
        assert got[(case, "min of A_bw - Phi abs(h_hat)")] < 0.0
    # exact h_d_dot (or no +-40 limit): h follows h_d, and the outer loop's coded sign,
    # e_x_dot = +sigma + k_x2 sgn(e_x), runs away within the first second
    for case in ("F4 analytic h_d_dot", "F4 no +-40 limit"):
        assert got[(case, until)] < 1.01 and got[(case, "max abs(x - x_r) after 1 s")] > 500.0
    assert got[("F4 analytic h_d_dot", "max abs(h_hat - h) after 0.05 s")] < 0.1
    # the damping outer sign needs the exact h_d_dot: with the relay it runs away at once;
    # with the chain rule it tracks (rms 2.3 µm) but grazes the denominator's zero near 8.5 s
    assert got[("outer sign -1", until)] < 1.01
    assert 1.5 < got[("outer sign -1, analytic h_d_dot", "rms(x - x_r) after 1 s")] < 3.5
    assert got[("outer sign -1, analytic h_d_dot", "min of A_bw - Phi abs(h_hat)")] < 0.0
    assert len(r.figures) == 3


@pytest.mark.slow
def test_the_relay_works_only_near_the_shipped_limit_and_step():
    """docs/letters.md, the finite-time letter: limits 30-40 µm/s track, 20 and 45 lose the loop near
    9 s; ode5 at 2e-4 s loses it, at 2.5e-5 s it tracks."""
    for limit, tracks in ((20.0, False), (30.0, True), (45.0, False)):
        m = _m(F.make_loop(h_d_dot_limit=limit))
        assert (m["t_stable_s"] == pytest.approx(15.0)) is tracks, limit
    for dt, tracks in ((2e-4, False), (2.5e-5, True)):
        m = F.metrics(*F.simulate(F.make_loop(), dt=dt))
        assert (m["t_stable_s"] == pytest.approx(15.0)) is tracks, dt
        if not tracks:
            assert 8.5 < m["t_stable_s"] < 9.5 and m["min_denominator_um_per_V"] < 0.0
    # the held output tracks at 2e-4 s too (max abs(x - x_r) after 1 s: 1.19 µm)
    m = F.metrics(*F.simulate(F.make_loop(h_d_dot="held"), dt=2e-4))
    assert m["t_stable_s"] == pytest.approx(15.0) and m["max_abs_error_um"] < 1.5
