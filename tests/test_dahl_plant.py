"""The Dahl stage as a plant block of both loops (issue 16, "adding a block is local").

``models.Dahl`` (the authors' Dahl letter and ``Dahl_control`` charts; docs/models.md,
"Dahl") against ``tests/reference.py``'s independent equations:

* its compiled rate (and ``.py_func``) is the reference's rate on random states;
* the corrected law's closed loop on ode5 against the reference's law, observer and stage;
* the continuous loop on every solver (ode5, adaptive, stiff) against a fine scipy run that
  resolves the switch of ``sgn(x2)`` with events: the error-controlled solvers to their
  tolerance, ode5 at first order (a fixed step across the jump of x2' errs by O(dt));
* through the stick phases (x2 = 0 held, a Filippov sliding mode) ode5 still converges at
  first order, while ``adaptive`` stops with a solver failure, not a wrong number;
* the sampled plant's RK4 substeps converge at fourth order to the reference on a ZOH
  staircase, and the sampled loop converges to the continuous one at first order in Ts;
* bad parameters: a ``PiezoloopError`` naming the field, one ``error:`` line on the CLI.

Units: µm, V, s (the authors' numbers for the stage's own parameters).
"""

import math

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import Gains, digital
from piezoloop import _kernels as K
from piezoloop.models import Dahl
from piezoloop.models.dahl import dahl_plant
from piezoloop.signals import Sine

import reference as R
from cli_helpers import assert_one_error_line, call

# an overdamped stage of 1 µm/V (the authors' Table I set moves 1.8e-6 µm/V, Dahl.script())
# with a hysteresis force of up to gamma alpha / beta = 2e4, i.e. 2 µm, and z_max = 10
STAGE = Dahl(m_p=1e-2, c_p=40.0, d_p=1e4, k_p=1e4, gamma=2e3, alpha=1.0, beta=0.1)
REST = pl.InitialConditions(x=0.0, h=0.0, x_hat=0.0, h_hat=0.0, u=0.0)


def _slope(hs, errs):
    return float(np.polyfit(np.log(hs), np.log(errs), 1)[0])


def _open_loop_reference(f_hz, t_end, record_dt=1e-3):
    t = np.arange(0.0, t_end + 0.5 * record_dt, record_dt)
    w = 2.0 * math.pi * f_hz
    return t, R.dahl_filippov(t, [0.0, 0.0, 0.0], STAGE,
                              lambda tt, ww: (50.0 * math.sin(w * tt), np.zeros(0)))


def _open_loop(f_hz, t_end, solver, **kw):
    return pl.simulate(params=STAGE, controller="open-loop",
                       voltage=Sine(amplitude=50.0, frequency=f_hz), t_end=t_end,
                       solver=solver, record_dt=1e-3, initial=REST, **kw)


@pytest.mark.parametrize("compiled", [True, False])
def test_the_kernel_rate_is_the_reference_rate(compiled, rng):
    rate = dahl_plant if compiled else dahl_plant.py_func
    pk = STAGE.kernel_pack()
    lay = np.array([0, 1, 3, 3, 4, 5, 6], dtype=np.int64)   # x1 | x2, z | ...
    for _ in range(50):
        x1, x2, z, u, dx, dh = rng.normal(scale=(5.0, 100.0, 5.0, 20.0, 3.0, 0.5))
        dz = np.zeros(7)
        v = rate(np.array([x1, x2, z, 0, 0, 0, 0.0]), u, 0.0, dx, dh, pk, lay, dz)
        want = R.dahl_f(x1, x2, z, u, np.sign(x2), STAGE)
        np.testing.assert_allclose(dz[:3], (want[0] + dx, want[1], want[2] + dh),
                                   rtol=1e-13, atol=1e-9)
        assert v == pytest.approx((STAGE.d_p * u - STAGE.gamma * np.sign(x2) * z) / STAGE.k_p,
                                  rel=1e-13, abs=1e-12)


def test_every_solver_matches_the_reference_across_a_reversal():
    """u = 50 sin(2 pi 2.5 t) up to 0.2 s: one reversal (rising to falling), where x2' jumps
    by 2 gamma z / m_p across x2 = 0 and the stage passes through (no stick)."""
    t, ref = _open_loop_reference(2.5, 0.2)
    assert np.any(np.diff(np.sign(ref[:, 1])) != 0)     # the switch is in the run
    r = _open_loop(2.5, 0.2, "adaptive", rtol=1e-10, atol=1e-10)
    assert np.max(np.abs(r.y - ref[:, 0])) < 1e-9
    assert np.max(np.abs(r.h - ref[:, 2])) < 1e-9       # Result.h is the Dahl state z
    # Rosenbrock's finite-difference Jacobian straddles the switch: 1e-6 is as tight as it
    # passes (1e-8 collapses its step there, docs/models.md)
    r = _open_loop(2.5, 0.2, "stiff", rtol=1e-6, atol=1e-6)
    assert not r.diverged and np.max(np.abs(r.y - ref[:, 0])) < 1e-5
    dts = (4e-5, 2e-5, 1e-5)
    errs = [np.max(np.abs(_open_loop(2.5, 0.2, "ode5", dt=dt).y - ref[:, 0])) for dt in dts]
    assert errs[-1] < 0.01
    assert abs(_slope(dts, errs) - 1.0) < 0.15


def test_ode5_converges_through_the_stick_phases_where_adaptive_gives_up():
    """A full period at 5 Hz: at the falling-to-rising reversal gamma z > 0 makes both sides
    of x2 = 0 accelerate towards it, and the stage sticks until the drive wins."""
    t, ref = _open_loop_reference(5.0, 0.4)
    stuck = ref[:, 1] == 0.0
    assert stuck.sum() >= 3                              # a stick phase of >= 3 records
    dts = (2e-5, 1e-5, 5e-6)
    errs = [np.max(np.abs(_open_loop(5.0, 0.4, "ode5", dt=dt).y - ref[:, 0])) for dt in dts]
    assert errs[-1] < 0.03
    assert abs(_slope(dts, errs) - 1.0) < 0.15
    with pytest.warns(Warning):
        r = _open_loop(5.0, 0.4, "adaptive", max_steps=20_000)
    assert r.diverged and r.divergence.kind == "solver"
    assert 0.14 < r.divergence.time_s < 0.2     # at the first stick (u's minimum)


def test_the_closed_loop_matches_the_reference_loop():
    """The corrected law (with the Bouc-Wen set 1 as its model) on the Dahl plant: ode5
    against the reference's law, observer (4) and the event-resolved stage, 0.2 s."""
    model = pl.TABLE_I[1]
    sc = pl.make_scenario(params=STAGE, model=model, warn=False)
    g, ref, ic = sc.gains, sc.reference, sc.initial

    def loop(t, w):
        x1, _, _, x_hat, h_hat, u, xi = w
        h_seen = h_hat if g.h_sat <= 0 else float(np.clip(h_hat, -g.h_sat, g.h_sat))
        u_dot, _ = R.corrected_law(t, x1, x_hat, h_seen, u, xi, g, ref, model)
        d_obs = R.observer_rates(np.array([x_hat, h_hat]), x1, u, u_dot, g.theta, model)
        return u, np.array([d_obs[0], d_obs[1], u_dot, x1 - R.reference_signal(t, ref)[0]])

    t = np.arange(0.0, 0.2 + 5e-4, 1e-3)
    w = R.dahl_filippov(t, [ic.x, 0.0, ic.h, ic.x_hat, ic.h_hat, ic.u, 0.0], STAGE, loop,
                        rtol=1e-10, atol=1e-10)
    assert np.any(np.diff(np.sign(w[:, 1])) != 0)      # the stage reverses in the run
    errs = []
    for dt in (4e-6, 2e-6, 1e-6):
        r = pl.simulate(params=STAGE, model=model, t_end=0.2, dt=dt, record_dt=1e-3,
                        warn=False)
        errs.append(np.max(np.abs(r.y - w[:, 0])))
        assert np.max(np.abs(r.u - w[:, 5])) < 2.0 * errs[-1] + 1e-9
    assert errs[2] < 1e-3 and errs[2] < 0.25 * errs[0]


def test_the_sampled_plant_converges_at_fourth_order_in_its_substeps():
    """The sampled plant under a rising ZOH staircase (x2 > 0 throughout): RK4 substeps
    against the reference integrated sample by sample with the level held."""
    Ts, n = 1e-3, 90
    levels = 50.0 * np.sin(2.0 * math.pi * 2.5 * (np.arange(n) + 0.5) * Ts)
    t = np.arange(n + 1) * Ts
    ref = R.dahl_filippov(t, [0.0, 0.0, 0.0], STAGE,
                          lambda tt, ww: (levels[min(int(tt / Ts * (1 - 1e-12)), n - 1)],
                                          np.zeros(0)))
    assert np.all(ref[1:, 1] > 0.0)
    subs, errs = (8, 16, 32), []
    for sub in subs:
        plant = digital.SampledPlant(STAGE, sample_time=Ts, delay_samples=0, substeps=sub,
                                     initial=REST)
        y = [plant.measure()]
        for k in range(n):
            assert plant.apply(levels[k]) == levels[k]
            y.append(plant.measure())
        errs.append(np.max(np.abs(np.array(y) - ref[:, 0])))
    assert plant.h == pytest.approx(ref[-1, 2], abs=1e-8)   # h reports z
    assert errs[-1] < 1e-7
    assert abs(_slope([Ts / s for s in subs], errs) - 4.0) < 0.3


def test_the_sampled_loop_converges_to_the_continuous_loop_at_first_order():
    """The corrected law (paper's gains, no delay, ideal converters) on the Dahl plant with
    the Bouc-Wen set 1 as its model: y of the sampled loop against the continuous ode5 run
    at 1e-6 s, for Ts = 10, 5, 2.5 µs (ZOH: first order)."""
    t_end = 0.5
    cont = pl.simulate(params=STAGE, model=pl.TABLE_I[1], t_end=t_end, dt=1e-6,
                       record_dt=1e-4, warn=False)
    assert not cont.diverged
    Tss, errs = (1e-5, 5e-6, 2.5e-6), []
    for Ts in Tss:
        r = pl.simulate(params=STAGE, model=pl.TABLE_I[1], t_end=t_end, sample_time=Ts,
                        delay_samples=0, gains=Gains(), warn=False)
        assert not r.diverged
        step = int(round(1e-4 / Ts))
        errs.append(np.max(np.abs(r.y[::step][:cont.y.size] - cont.y)))
    assert errs[-1] < 0.15
    assert abs(_slope(Tss, errs) - 1.0) < 0.15


def test_the_dahl_plant_is_a_kind_with_its_block_in_the_layout():
    r = pl.simulate(params=STAGE, model=pl.TABLE_I[1], t_end=0.01, warn=False)
    assert r.layout.names[:3] == ("x", "x2", "z")
    np.testing.assert_array_equal(r.block("plant")["z"], r.h)
    assert pl.models.KINDS["dahl"] is Dahl and K.PLANT_BLOCKS[Dahl].advance is not None
    # quasi-static slopes on both branches, from dz/dx1 = -alpha - beta s z
    up, down = STAGE.branch_slopes(0.0)
    assert up == pytest.approx(1e4 / (1e4 - 2e3)) and down == pytest.approx(1e4 / (1e4 + 2e3))


@pytest.mark.parametrize("field, value, message", [
    ("m_p", 0.0, "m_p must be > 0"), ("k_p", -1.0, "k_p must be > 0"),
    ("c_p", -1.0, "c_p must be >= 0"), ("beta", -0.1, "beta must be >= 0"),
    ("alpha", math.inf, "alpha must be finite")])
def test_bad_dahl_parameters_are_refused(field, value, message):
    with pytest.raises(pl.PiezoloopError, match=message):
        pl.make_scenario(params=STAGE._replace(**{field: value}))
    with pytest.raises(pl.PiezoloopError, match=message):
        digital.SampledPlant(STAGE._replace(**{field: value}), sample_time=1e-4)


def test_the_sampled_loop_refuses_modes_on_a_dahl_plant():
    with pytest.raises(pl.PiezoloopError, match="its own stage"):
        digital.SampledPlant(STAGE, sample_time=1e-4, modes=[(2000.0, 0.02)])


def test_a_bad_dahl_scenario_file_is_one_error_line(tmp_path, capsys):
    f = tmp_path / "dahl.toml"
    f.write_text('[plant]\nkind = "dahl"\nm_p = -0.01\nc_p = 40.0\nd_p = 1e4\nk_p = 1e4\n'
                 'gamma = 2e3\nalpha = 1.0\nbeta = 0.1\n')
    out = tmp_path / "r.npz"
    line = assert_one_error_line(*call(capsys, "simulate", "--scenario", f, "--t-end", "0.01",
                                       "--save", out))
    assert "m_p must be > 0" in line
    assert not out.exists()
