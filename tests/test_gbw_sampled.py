"""The generalized Bouc-Wen plant in the sampled loop (issue 16, "adding a block is local").

``models.GeneralizedBoucWen``'s sampled plant (``gbw_advance``, ``gbw_jump``; docs/models.md,
"Generalized Bouc-Wen", "The sampled plant") against ``tests/reference.py``'s independent
integrations:

* the jump across a voltage step against (G1) integrated in u by ``solve_ivp`` (u = 0 a
  break, h = 0 an event), for n = 1 (closed form) and n = 0.7, 1.5, 2 (RK4 in u), on moves
  that cross u = 0 and h = 0;
* with the betas at 0 and n = 1 the jump has the bits of ``bw_jump`` and the sampled loop
  the bits of the Bouc-Wen plant's, with a slewing amplifier, an amplifier bandwidth and
  the paper's disturbance;
* the sampled plant against (G1)-(1b) integrated in time under the same staircase (each
  step a 1e-10 s ramp), and through an amplifier with bandwidth and slew (h exact along
  its output, x second order in the substeps);
* the corrected law's sampled loop (a Bouc-Wen model) on a generalized plant tracks, and
  converges to the continuous loop at first order in Ts.

Units: µm, V, s.
"""

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import Gains, digital
from piezoloop import _digital_kernels as DK
from piezoloop.models import GeneralizedBoucWen
from piezoloop.models.generalized_bouc_wen import gbw_jump

import reference as R

PUBLISHED = GeneralizedBoucWen.published()
BOUNDED = GeneralizedBoucWen(d_p=1.0773, A_bw=0.40648, B_bw=0.01, G_bw=0.006, beta_2=0.0015,
                             beta_3=-0.001, beta_4=-0.0005, beta_5=0.0005, beta_6=0.0003,
                             tau=1e-3)
"""A bounded generalized set (that of ``tests/test_stage_identification.py``)."""
REST = pl.InitialConditions(x=0.0, h=0.0, x_hat=0.0, h_hat=0.0, u=0.0)


def _jump(g, h, u0, u1):
    return gbw_jump(h, u0, u1, g.A_bw, g.B_bw, g.G_bw, g.beta_2, g.beta_3, g.beta_4,
                    g.beta_5, g.beta_6, g.n_bw)


@pytest.mark.parametrize("n_bw, tol", [(1.0, 1e-11), (0.7, 2e-8), (1.5, 2e-8), (2.0, 2e-8)])
def test_the_jump_is_g1_integrated_in_u(n_bw, tol):
    """Random moves of up to 120 V (seeded) with the published betas: the relative error
    (to max(1 µm, |h|)) against solve_ivp at rtol 1e-13; measured 3.5e-12 (n = 1),
    2.5e-9, 1.3e-9, 5.4e-10 (n = 0.7, 1.5, 2) on 200 moves (docs/models.md)."""
    rng = np.random.default_rng(16)
    g = PUBLISHED._replace(n_bw=n_bw)
    errs, cross_u, cross_h = [], 0, 0
    for _ in range(80):
        h0 = rng.normal(scale=30.0 if n_bw <= 1.0 else 8.0)
        u0, u1 = rng.uniform(-60.0, 60.0, size=2)
        want = R.gbw_jump_ode(h0, u0, u1, g)
        errs.append(abs(_jump(g, h0, u0, u1) - want) / max(1.0, abs(want)))
        cross_u += u0 * u1 < 0.0
        cross_h += h0 * want < 0.0
    assert cross_u > 10 and cross_h > 10       # both splits are exercised
    assert max(errs) < tol


@pytest.mark.parametrize("n_bw", [1.0, 1.5])
def test_the_jump_as_py_func_is_the_compiled_jump(n_bw):
    rng = np.random.default_rng(3)
    g = PUBLISHED._replace(n_bw=n_bw)
    args = (g.A_bw, g.B_bw, g.G_bw, g.beta_2, g.beta_3, g.beta_4, g.beta_5, g.beta_6, g.n_bw)
    for _ in range(20):
        h0 = rng.normal(scale=8.0)
        u0, u1 = rng.uniform(-60.0, 60.0, size=2)
        want = R.gbw_jump_ode(h0, u0, u1, g)
        got = gbw_jump.py_func(h0, u0, u1, *args)
        assert got == pytest.approx(gbw_jump(h0, u0, u1, *args), rel=1e-12, abs=1e-12)
        assert abs(got - want) < 2e-8 * max(1.0, abs(want))


def test_the_jump_of_a_held_level_or_from_zero_is_right():
    g = PUBLISHED._replace(n_bw=1.5)
    assert _jump(g, 3.0, 10.0, 10.0) == 3.0
    # from h = 0 at u = 0, a small move: h ~ A_bw du (|h|^n du is second order)
    du = 1e-6
    assert _jump(g, 0.0, 0.0, du) == pytest.approx(g.A_bw * du, rel=1e-8)
    assert _jump(g, 0.0, 0.0, -du) == pytest.approx(-g.A_bw * du, rel=1e-8)


def test_the_jump_at_zero_betas_is_bw_jump_bits():
    rng = np.random.default_rng(7)
    for p in pl.TABLE_I.values():
        g = GeneralizedBoucWen.from_bouc_wen(p)
        for _ in range(200):
            h0 = rng.normal(scale=20.0) if rng.random() > 0.1 else 0.0
            u0, u1 = rng.uniform(-80.0, 80.0, size=2)
            assert _jump(g, h0, u0, u1) == DK.bw_jump(h0, u1 - u0, p.A_bw, p.B_bw, p.G_bw)


@pytest.mark.parametrize("extra", [
    dict(digital.REALISTIC),
    dict(sample_time=1e-4, delay_samples=1, disturbance="paper",
         amplifier=digital.Amplifier(bandwidth_hz=2000.0, slew_V_per_ms=5.0))],
    ids=["realistic", "bandwidth-and-disturbance"])
def test_the_sampled_loop_at_zero_betas_is_the_bouc_wen_run(extra):
    p = pl.TABLE_I[1]
    a = pl.simulate(params=GeneralizedBoucWen.from_bouc_wen(p), model=p, t_end=0.3,
                    warn=False, **extra)
    b = pl.simulate(params=p, model=p, t_end=0.3, warn=False, **extra)
    assert not b.diverged
    for name in ("y", "u", "h", "x_hat", "h_hat"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


@pytest.mark.parametrize("g", [PUBLISHED, PUBLISHED._replace(n_bw=1.5)], ids=["n1", "n1.5"])
def test_the_sampled_plant_is_g1_in_time_on_its_staircase(g):
    """60 sin(2 pi 25 t) V held at Ts = 0.2 ms (steps of up to 1.9 V; u and h cross 0
    twice): the sampled plant's x and h against (G1)-(1b) integrated in time, each step a
    1e-10 s ramp (whose x error, about 1e-7 of the steps of v, is the bound's floor)."""
    Ts, n = 2e-4, 200
    levels = 60.0 * np.sin(2.0 * np.pi * 25.0 * (np.arange(n) + 1) * Ts)
    xs, hs = R.gbw_staircase_ode(levels, Ts, 0.0, g, 0.0, 0.0)
    assert np.any(np.diff(np.sign(hs)) != 0)
    plant = digital.SampledPlant(g, sample_time=Ts, delay_samples=0, initial=REST,
                                 model=pl.TABLE_I[1])
    y, h = [], []
    for level in levels:
        assert plant.apply(level) == level
        y.append(plant.measure())
        h.append(plant.h)
    assert np.max(np.abs(np.array(h) - hs)) < 1e-7
    assert np.max(np.abs(np.array(y) - xs)) < 3e-6
    assert np.ptp(xs) > 50.0


@pytest.mark.parametrize("g", [PUBLISHED, PUBLISHED._replace(n_bw=1.5)], ids=["n1", "n1.5"])
def test_along_the_amplifier_lag_h_is_exact_and_x_second_order_in_the_substeps(g):
    """The same staircase through a 2 kHz amplifier slewing at 20 V/ms (its knee 1.6 V:
    the larger steps slew): against (G1)-(1b) with the amplifier's state in time
    (``reference.gbw_lagged_staircase_ode``). h follows the lagged output exactly at any
    substep count (measured 1.5e-8 / 3.4e-9 µm, the reference's floor); x, driven by v at
    each substep's middle, converges at second order (7.5e-3 to 1.1e-4 µm, n = 1)."""
    Ts, n = 2e-4, 200
    levels = 60.0 * np.sin(2.0 * np.pi * 25.0 * (np.arange(n) + 1) * Ts)
    amp = digital.Amplifier(bandwidth_hz=2000.0, slew_V_per_ms=20.0)
    wc, slew = 2.0 * np.pi * 2000.0, 20e3
    xs, hs = R.gbw_lagged_staircase_ode(levels, Ts, 0.0, g, wc, slew, 0.0, 0.0)
    subs, errs = (4, 8, 16, 32), []
    for sub in subs:
        plant = digital.SampledPlant(g, sample_time=Ts, delay_samples=0, initial=REST,
                                     model=pl.TABLE_I[1], amplifier=amp, substeps=sub)
        y, h = [], []
        for level in levels:
            plant.apply(level)
            y.append(plant.measure())
            h.append(plant.h)
        assert np.max(np.abs(np.array(h) - hs)) < 5e-8
        errs.append(np.max(np.abs(np.array(y) - xs)))
    assert errs[-1] < 4e-4
    slope = float(np.polyfit(np.log(subs), np.log(errs), 1)[0])
    assert abs(slope + 2.0) < 0.2


@pytest.mark.parametrize("g", [BOUNDED, BOUNDED._replace(n_bw=1.2)], ids=["n1", "n1.2"])
def test_the_corrected_sampled_loop_tracks_a_generalized_plant(g):
    """The issue's realistic sampled loop, the corrected law with Table I set 1 as its
    model: the error after 0.5 s stays below 0.01 µm (measured 0.0054 and 0.0061 µm) of a
    47 µm reference, while the plant's h swings by over 3 µm, and within 2x the error on
    the Bouc-Wen plant that is its model (0.0057 µm)."""
    p = pl.TABLE_I[1]
    assert g.boundedness()["bounded"]
    r = pl.simulate(params=g, model=p, t_end=1.0, warn=False, **digital.REALISTIC)
    b = pl.simulate(params=p, model=p, t_end=1.0, warn=False, **digital.REALISTIC)
    assert not r.diverged
    late = r.t >= 0.5
    err = np.max(np.abs(r.y - r.y_d)[late])
    assert np.ptp(r.h[late]) > 3.0 and np.ptp(r.y_d) > 40.0
    assert err < 0.01
    assert err < 2.0 * np.max(np.abs(b.y - b.y_d)[late])


def test_the_sampled_loop_converges_to_the_continuous_loop_at_first_order():
    """The corrected law (paper's gains, no delay, ideal converters) on BOUNDED with the
    Bouc-Wen set 1 as its model: y of the sampled loop against the continuous ode5 run at
    1e-6 s, for Ts = 10, 5, 2.5 µs (ZOH: first order; measured 9.2e-3, 4.6e-3, 2.3e-3 µm
    over 0.5 s)."""
    t_end = 0.3
    cont = pl.simulate(params=BOUNDED, model=pl.TABLE_I[1], t_end=t_end, dt=1e-6,
                       record_dt=1e-4, warn=False)
    assert not cont.diverged
    Tss, errs = (1e-5, 5e-6, 2.5e-6), []
    for Ts in Tss:
        r = pl.simulate(params=BOUNDED, model=pl.TABLE_I[1], t_end=t_end, sample_time=Ts,
                        delay_samples=0, gains=Gains(), warn=False)
        assert not r.diverged
        step = int(round(1e-4 / Ts))
        errs.append(np.max(np.abs(r.y[::step][:cont.y.size] - cont.y)))
    assert errs[-1] < 0.005
    slope = float(np.polyfit(np.log(Tss), np.log(errs), 1)[0])
    assert abs(slope - 1.0) < 0.15


def test_the_generalized_model_is_a_sampled_plant_kind():
    assert GeneralizedBoucWen in digital.SAMPLED_PLANT_KINDS
    with pytest.raises(pl.PiezoloopError, match="n_bw must be > 0"):
        digital.SampledPlant(BOUNDED._replace(n_bw=0.0), sample_time=1e-4)
