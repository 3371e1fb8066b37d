"""Hysteresis models (``piezoloop.models``): rates, reductions, boundedness, fits.

* the generalized Bouc-Wen kernel is eq. (1a) bit for bit at betas 0, n = 1, and
  a closed loop on it gives the Bouc-Wen run's bits; it is eq. (1) of Flores,
  Aldana and Rakotondrabe (2022) at G_bw = 0; their published set makes the
  loop asymmetric, and fails the bounded class for real (an exact growth rate);
* the kernels' rates against ``tests/reference.py``, compiled and ``.py_func``;
* a Prandtl-Ishlinskii plant's play states follow the exact algebraic play
  operator; ``PrandtlIshlinskii.approximating`` fits set 1's steady loops from
  15 to 120 V within 2 % of their range (on amplitudes it was not fitted on
  too), recovers a PI model's weights from its own loops, and cannot go below
  about 1.5 % with four times the plays (the class's congruent branches).
"""

import math

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import _kernels as K
from piezoloop import models as M
from piezoloop.models.prandtl_ishlinskii import loop_error
from piezoloop.models import generalized_bouc_wen as GBW
from piezoloop.models import prandtl_ishlinskii as PI

import reference as R


def test_kinds_name_the_models_and_their_states():
    for name, cls in M.KINDS.items():
        assert cls.kind == name
    pi = M.PrandtlIshlinskii(thresholds=(0.0, 1.0, 2.0), weights=(1.0, 0.5, 0.2))
    assert pi.n_states == 3 and M.BoucWen.n_states == 1
    # field names are the TOML keys: a dict of them rebuilds the model
    g = M.GeneralizedBoucWen(1.0, 0.4, 0.01, 0.005, beta_2=0.001)
    assert M.from_dict("generalized-bouc-wen", g._asdict()) == g
    with pytest.raises(TypeError, match="unknown key"):
        M.from_dict("bouc-wen", {"d_p": 1.0, "A_bw": 0.4, "B_bw": 0.0, "G_bw": 0.0, "k": 1.0})


def test_every_model_registers_its_plant_block_once_under_its_kinds_position():
    for code, (name, cls) in enumerate(M.KINDS.items()):
        assert M.KERNEL_KIND[name] == code and cls in K.PLANT_BLOCKS
    assert [c for c, _ in K.plant_entries("rate")] == list(range(len(M.KINDS)))
    # the first three keep the codes the letters name (_kernels.KIND_*)
    assert (M.KERNEL_KIND["bouc-wen"], M.KERNEL_KIND["generalized-bouc-wen"],
            M.KERNEL_KIND["prandtl-ishlinskii"]) == (
        K.KIND_BOUC_WEN, K.KIND_GENERALIZED_BOUC_WEN, K.KIND_PRANDTL_ISHLINSKII)
    with pytest.raises(ValueError, match="already registered"):
        K.register_plant(M.PrandtlIshlinskii, K.PLANT_BLOCKS[M.PrandtlIshlinskii].rate)


def test_generalized_rate_at_zero_betas_is_bouc_wen_bits(kernel, rng):
    for p in pl.TABLE_I.values():
        pk = M.GeneralizedBoucWen.from_bouc_wen(p).kernel_pack()
        for h, u, u_dot in rng.normal(0.0, [20.0, 60.0, 300.0], size=(200, 3)):
            g = kernel(GBW.generalized_bouc_wen_rate)(h, u, u_dot, pk)
            b = K.bouc_wen_rate(h, u_dot, p.A_bw, p.B_bw, p.G_bw)
            assert g == b


@pytest.mark.parametrize("controller", ["corrected", "published"])
@pytest.mark.parametrize("disturbance", ["none", "paper"])
def test_generalized_plant_at_zero_betas_gives_the_bouc_wen_run(controller, disturbance):
    p = pl.TABLE_I[2]
    a = pl.simulate(params=p, controller=controller, disturbance=disturbance, t_end=1.0)
    b = pl.simulate(params=M.GeneralizedBoucWen.from_bouc_wen(p), model=p,
                    controller=controller, disturbance=disturbance, t_end=1.0)
    assert a.scenario.fast and not b.scenario.fast
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.u_dot, b.u_dot)


def test_generalized_rate_matches_reference(kernel, rng):
    for _ in range(100):
        betas = dict(zip(("beta_2", "beta_3", "beta_4", "beta_5", "beta_6"),
                         rng.normal(0.0, 0.004, 5)))
        g = M.GeneralizedBoucWen(d_p=1.0, A_bw=0.4, B_bw=0.008, G_bw=0.004,
                                 n_bw=float(rng.choice([1.0, 0.7, 1.5, 2.0])), **betas)
        h, u, u_dot = rng.normal(0.0, [20.0, 60.0, 300.0])
        got = kernel(GBW.generalized_bouc_wen_rate)(h, u, u_dot, g.kernel_pack())
        want = R.generalized_bouc_wen_f(h, u, u_dot, g)
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)
        assert float(g.rate(h, u, u_dot)) == pytest.approx(want, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("set_number", [1, 2, 3, 4])
def test_generalized_boundedness_reduces_to_ikhouane_rodellar(set_number):
    p = pl.TABLE_I[set_number]
    g = M.GeneralizedBoucWen.from_bouc_wen(p).boundedness()
    b = pl.boundedness_class(p)
    assert g["bounded"] == b["bounded"]
    if b["bounded"]:
        assert g["h_bound"] == pytest.approx(b["h_bound"], rel=1e-12)


def test_generalized_asymmetric_loop_stays_within_its_bound():
    """An asymmetric bounded set: open-loop h never leaves (A_bw / min psi)^(1/n)."""
    g = M.GeneralizedBoucWen(d_p=1.0773, A_bw=0.40648, B_bw=0.012, G_bw=0.004,
                             beta_2=0.002, beta_5=0.001, n_bw=1.0)
    cls = g.boundedness()
    assert cls["bounded"]
    u = 150.0 * np.sin(np.linspace(0.0, 6 * np.pi, 6001))
    volt = np.array([K.SIG_SINES, 0.0, 1.0, 150.0, 2 * np.pi * 0.1, 0.0])
    r = pl.simulate(params=g, controller="open-loop", voltage=volt, t_end=30.0, dt=1e-3,
                    initial=pl.InitialConditions(0.0, 0.0, 0.0, 0.0, 0.0))
    assert not r.diverged and u.size
    assert np.max(np.abs(r.h)) <= cls["h_bound"] * (1 + 1e-9)
    # asymmetric: the loop's top and bottom differ
    assert abs(r.h.max() + r.h.min()) > 0.1


def _flores_2022_eq_1(h, u, u_dot, alpha, m, beta):
    """h_dot of eq. (1) of Flores, Aldana and Rakotondrabe (2022), as printed (delta_h = 0)."""
    sgn = np.sign
    phi = (beta[0] * sgn(u_dot * h) + beta[1] * sgn(u_dot * u) + beta[2] * sgn(u * h)
           + beta[3] * sgn(u_dot) + beta[4] * sgn(h) + beta[5] * sgn(u))
    return u_dot * (alpha - abs(h) ** m * phi)


def test_generalized_model_at_g_0_is_the_2022_letters_equation_1(kernel, rng):
    g = M.GeneralizedBoucWen.published()
    beta = (0.0032, 0.0035, -0.0010, -0.0003, -0.0002, 0.0004)   # Section V of the letter
    assert (g.B_bw, g.beta_2, g.beta_3, g.beta_4, g.beta_5, g.beta_6) == beta
    assert (g.G_bw, g.n_bw, g.A_bw, g.d_p, g.tau) == (0.0, 1.0, 0.9, 1.6, 1e-3)
    for _ in range(200):
        m = float(rng.choice([1.0, 0.6, 2.0]))
        betas = tuple(rng.normal(0.0, 0.004, 6))
        model = M.GeneralizedBoucWen(d_p=1.0, A_bw=0.4, B_bw=betas[0], n_bw=m,
                                     **dict(zip(("beta_2", "beta_3", "beta_4", "beta_5", "beta_6"),
                                                betas[1:])))
        h, u, u_dot = rng.normal(0.0, [20.0, 60.0, 300.0])
        got = kernel(GBW.generalized_bouc_wen_rate)(h, u, u_dot, model.kernel_pack())
        assert got == pytest.approx(_flores_2022_eq_1(h, u, u_dot, 0.4, m, betas), rel=1e-12, abs=1e-12)
        got = kernel(GBW.generalized_bouc_wen_rate)(h, u, u_dot, g.kernel_pack())
        assert got == pytest.approx(_flores_2022_eq_1(h, u, u_dot, 0.9, 1.0, beta), rel=1e-12, abs=1e-12)


def _open_loop(model, volt, t_end, h0):
    return pl.simulate(params=model, controller="open-loop", voltage=volt, t_end=t_end, dt=1e-3,
                       initial=pl.InitialConditions(0.0, h0, 0.0, 0.0, 0.0), warn=False)


def _point_symmetry_defect(r, period=10.0):
    """max_u |v_up(u) + v_down(-u)| (µm) on the last period: 0 for a loop symmetric about 0."""
    last = r.t >= r.t[-1] - period
    u, v = r.u[last], (r.scenario.plant.d_p * r.u - r.h)[last]
    rising = np.gradient(u) > 0
    grid = np.linspace(-0.95, 0.95, 191) * np.max(np.abs(u))
    def branch(mask):
        order = np.argsort(u[mask])
        return np.interp(grid, u[mask][order], v[mask][order])
    v_up, v_down = branch(rising), branch(~rising)
    return float(np.max(np.abs(v_up + v_down[::-1])))


def test_published_generalized_loop_is_asymmetric_and_periodic():
    """The letter's betas "indicate [the loop's] asymmetry level": 100 V, 0.1 Hz, from h(0) = -2.

    Without them (betas 2..6 at 0, the same B_bw) the steady loop is point
    symmetric about the origin (h between -87.05 and 87.05 µm); with them its
    rising branch is not the falling one reflected (h between -81.93 and
    85.42 µm, a defect of 4.5 µm). The transient from rest takes about ten
    periods; the twelfth repeats the eleventh.
    """
    volt = np.array([K.SIG_SINES, 0.0, 1.0, 100.0, 2 * np.pi * 0.1, 0.0])
    g = M.GeneralizedBoucWen.published()
    sym = g._replace(beta_2=0.0, beta_3=0.0, beta_4=0.0, beta_5=0.0, beta_6=0.0)
    r, r_sym = _open_loop(g, volt, 120.0, -2.0), _open_loop(sym, volt, 120.0, -2.0)
    assert not r.diverged and not r_sym.diverged
    asym, asym_sym = _point_symmetry_defect(r), _point_symmetry_defect(r_sym)
    assert asym > 2.0 and asym_sym < 1e-3, (asym, asym_sym)
    period = 10000   # samples of 10 s at 1e-3 s
    np.testing.assert_allclose(r.h[-period:], r.h[-2 * period:-period], rtol=0, atol=1e-2)


def test_published_generalized_set_is_outside_the_bounded_class_for_real():
    """u = -20 + 10 sin(2 pi t), h(0) = 40 µm: u < 0 < h throughout, where psi_out < psi_back.

    On each branch dh/du = A_bw - h psi (n = 1, the signs fixed), linear in h,
    so one cycle maps h affinely with slope exp((psi_back - psi_out) 2a),
    2a = 20 V of travel each way: the differences of h at successive tops
    grow by that factor, exp(0.024), and h without bound.
    """
    g = M.GeneralizedBoucWen.published()
    cls = g.boundedness()
    assert not cls["bounded"]
    assert "psi > 0 for sgn(u) = -1, sgn(u_dot) = +1, u_dot h > 0" in cls["violations"]
    psi_out, psi_back = float(g.psi(-1.0, 1.0, 1.0)), float(g.psi(-1.0, -1.0, 1.0))
    assert psi_out == pytest.approx(-0.0002) and psi_back == pytest.approx(0.0010)
    volt = np.array([K.SIG_SINES, -20.0, 1.0, 10.0, 2 * np.pi, 0.0])
    r = _open_loop(g, volt, 40.25, 40.0)
    assert not r.diverged and np.all(r.u < 0.0) and np.all(r.h > 0.0)
    tops = r.h[np.searchsorted(r.t, np.arange(0.25, 40.0, 1.0) - 1e-9)]   # u at -10 V
    ratio = np.diff(tops)[1:] / np.diff(tops)[:-1]
    np.testing.assert_allclose(ratio, math.exp((psi_back - psi_out) * 20.0), rtol=1e-6)
    assert tops[-1] > 2.0 * tops[0]


def test_play_rate_matches_reference(kernel, rng):
    for p, u, u_dot, r in rng.normal(0.0, [5.0, 5.0, 10.0, 3.0], size=(500, 4)):
        r = abs(r)
        assert kernel(PI.play_rate)(p, u, u_dot, r) == R.play_rate(p, u, u_dot, r)


@pytest.mark.parametrize("solver", ["ode5", "adaptive"])
def test_prandtl_ishlinskii_plays_follow_the_exact_play_operator(solver):
    """Open loop, u = 100 sin(pi t): each p_i within |u_dot| dt of max(u - r, min(u + r, p))."""
    pi = M.PrandtlIshlinskii(thresholds=(0.0, 10.0, 35.0, 70.0), weights=(0.6, 0.3, 0.2, 0.1))
    volt = np.array([K.SIG_SINES, 0.0, 1.0, 100.0, math.pi, 0.0])
    dt = 1e-4
    r = pl.simulate(params=pi, controller="open-loop", voltage=volt, t_end=4.0, dt=dt,
                    solver=solver, initial=pl.InitialConditions(0.0, 0.0, 0.0, 0.0, 0.0))
    assert not r.diverged
    plays = r.block("plant")
    u_dot_max = 100.0 * math.pi
    for i, thr in enumerate(pi.thresholds):
        exact = M.play_exact(r.u, thr)
        err = np.max(np.abs(plays[f"p_{i + 1}"] - exact))
        assert err <= 2.0 * u_dot_max * dt, (thr, err)
    # v = sum w_i p_i drives (1b): r.h is d_p u - v with the model's d_p
    v = pi.output(np.column_stack([plays[f"p_{i + 1}"] for i in range(4)]))
    np.testing.assert_allclose(r.h, r.scenario.model.d_p * r.u - v, rtol=0, atol=1e-12)


def test_prandtl_ishlinskii_response_is_the_play_sum():
    pi = M.PrandtlIshlinskii(thresholds=(0.0, 2.0), weights=(1.0, 0.5))
    u = np.array([0.0, 1.0, 3.0, 5.0, 4.0, 2.0, 0.0])
    v, p = pi.response(u)
    np.testing.assert_array_equal(p[:, 0], u)
    np.testing.assert_array_equal(p[:, 1], [0.0, 0.0, 1.0, 3.0, 3.0, 3.0, 2.0])
    np.testing.assert_array_equal(v, p[:, 0] + 0.5 * p[:, 1])


@pytest.fixture(scope="module")
def pi_set_1():
    return M.PrandtlIshlinskii.approximating(pl.TABLE_I[1], n_operators=10, u_max=120.0)


@pytest.mark.parametrize("amplitude", [15.0, 20.0, 45.0, 70.0, 94.0, 110.0, 120.0])
def test_prandtl_ishlinskii_fit_within_2_percent_of_each_loop(pi_set_1, amplitude):
    """Steady loops (second period from rest) of set 1, fitted on 15, 30, 45, 60, 80, 100, 120 V.

    Measured (docs/models.md): 1.42-1.82 % from 15 to 120 V, 20, 70, 94 and
    110 V held out; 94 V is the closed loop's peak voltage.
    """
    assert loop_error(pi_set_1, pl.TABLE_I[1], amplitude) < 0.02
    assert all(w >= 0.0 for w in pi_set_1.weights)
    assert pi_set_1.thresholds == tuple(120.0 * i / 10 for i in range(10))


@pytest.mark.parametrize("method", ["minimax", "nnls"])
def test_prandtl_ishlinskii_fit_recovers_a_pi_models_weights(method):
    truth = M.PrandtlIshlinskii(thresholds=tuple(120.0 * i / 10 for i in range(10)),
                                weights=(0.62, 0.11, 0.0, 0.07, 0.05, 0.0, 0.03, 0.02, 0.015, 0.01))
    fit = M.PrandtlIshlinskii.approximating(truth, n_operators=10, u_max=120.0, method=method)
    assert fit.thresholds == truth.thresholds
    np.testing.assert_allclose(fit.weights, truth.weights, rtol=0, atol=1e-12)


def test_prandtl_ishlinskii_fit_floor_is_the_class_not_the_resolution():
    """Four times the plays leave the worst fitted loop above 1.5 %: PI branches are congruent.

    After a reversal set 1's v runs straight (slope d_p - A_bw) for a travel
    h_r / A_bw that grows with the loop; a PI branch is one function of the
    travel for every loop (Masing), docs/models.md.
    """
    p = pl.TABLE_I[1]
    errors = {}
    for n in (10, 40):
        pi = M.PrandtlIshlinskii.approximating(p, n_operators=n, u_max=120.0)
        errors[n] = max(loop_error(pi, p, a) for a in 120.0 * M.prandtl_ishlinskii.FIT_AMPLITUDES)
    assert 0.015 < errors[40] <= errors[10] < 0.02, errors


def test_prandtl_ishlinskii_plant_closed_loop_error(pi_set_1):
    """The default fit as the plant, the corrected law and observer on set 1's Bouc-Wen.

    Measured (docs/models.md): max |e| = 0.0444 µm for t >= 2 s, every peak
    15-18 ms after a play engages; |h_hat - h| <= 0.67 µm.
    """
    r = pl.simulate(params=pi_set_1, model=pl.TABLE_I[1], controller="corrected", t_end=10.0)
    late = r.t >= 2.0
    assert not r.diverged
    assert np.max(np.abs(r.y - r.y_d)[late]) < 0.05
    assert np.max(np.abs(r.h_hat - r.h)[late]) < 1.0


def test_prandtl_ishlinskii_fit_refuses_bad_arguments():
    with pytest.raises(ValueError, match="method must be"):
        M.PrandtlIshlinskii.approximating(pl.TABLE_I[1], method="lsq")
    with pytest.raises(ValueError, match="n_operators"):
        M.PrandtlIshlinskii.approximating(pl.TABLE_I[1], n_operators=0)
    with pytest.raises(TypeError):
        M.PrandtlIshlinskii.approximating(pl.TABLE_I[1], n_plays=10)
    with pytest.raises(TypeError, match="BoucWen or a PrandtlIshlinskii"):
        M.PrandtlIshlinskii.approximating(M.GeneralizedBoucWen.published())


def test_bad_models_are_refused():
    with pytest.raises(pl.PiezoloopError, match="thresholds must be >= 0"):
        pl.make_scenario(params=M.PrandtlIshlinskii((-1.0,), (1.0,)))
    with pytest.raises(pl.PiezoloopError, match="same, nonzero, length"):
        pl.make_scenario(params=M.PrandtlIshlinskii((0.0, 1.0), (1.0,)))
    with pytest.raises(pl.PiezoloopError, match="must be a BoucWen"):
        pl.make_scenario(params=pl.TABLE_I[1], model=M.GeneralizedBoucWen.from_bouc_wen(pl.TABLE_I[1]))
    with pytest.raises(pl.PiezoloopError, match="Prandtl-Ishlinskii plant has none"):
        pl.make_scenario(1, "corrected", "paper", params=M.PrandtlIshlinskii((0.0,), (1.0,)))
    with pytest.raises(pl.PiezoloopError, match="tau must be > 0"):
        pl.make_scenario(params=M.GeneralizedBoucWen(1.0, 0.4, 0.01, 0.0, tau=0.0))


def test_result_states_by_block():
    r = pl.simulate(t_end=0.01)
    assert r.layout.names == ("x", "h", "x_hat", "h_hat", "u", "xi")
    assert list(r.block("plant")) == ["x", "h"]
    np.testing.assert_array_equal(r.block("observer")["h_hat"], r.h_hat)
    np.testing.assert_array_equal(r.block("controller")["u"], r.u)
    pi = M.PrandtlIshlinskii(thresholds=(0.0, 5.0, 9.0), weights=(1.0, 0.1, 0.1))
    r = pl.simulate(params=pi, model=pl.TABLE_I[1], t_end=0.01)
    assert r.layout.names == ("x", "p_1", "p_2", "p_3", "x_hat", "h_hat", "u", "xi")
    assert r.states.shape == (r.t.size, 8)
    np.testing.assert_array_equal(r.block("plant")["x"], r.y)
    np.testing.assert_array_equal(r.block("controller")["xi"], r.xi)
    with pytest.raises(KeyError, match="no block"):
        r.block("laws")
