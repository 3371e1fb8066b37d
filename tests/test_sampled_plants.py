"""The sampled-data loop on other true plants and with the published law.

* A Prandtl-Ishlinskii true plant (``models.PrandtlIshlinskii``, docs/models.md
  (P1)-(P2)) under the controllers' Bouc-Wen model: the sampled plant against
  ``play_exact`` and the exact ZOH recursion of (1b) on the same applied
  staircase, against the Bouc-Wen plant in the linear limit, and against the
  continuous general path as the sample time shrinks.
* The published law (eq. (8), (21) as printed) as a digital law: the compiled
  step against the printed formulas, the sampled loop against the continuous
  one as Ts -> 0, and its divergence reported, not raised.

Units: µm, V, s.
"""

import math

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import TABLE_I, Gains, PiezoloopError, digital
from piezoloop import _digital_kernels as DK
from piezoloop.models import PrandtlIshlinskii, play_exact

SET1 = TABLE_I[1]
REST = pl.InitialConditions(x=0.0, h=0.0, x_hat=0.0, h_hat=0.0, u=0.0)


@pytest.fixture(scope="module")
def pi_plant():
    return PrandtlIshlinskii.approximating(SET1)


# --- Prandtl-Ishlinskii plant ------------------------------------------------------------

def test_pi_plant_follows_the_play_operators_on_the_applied_staircase(pi_plant):
    """y and h of the sampled PI plant equal play_exact on the recorded levels, fed to the
    exact ZOH recursion x[k+1] = a x[k] + (1 - a) v[k], a = exp(-Ts/tau), of (1b)."""
    R = digital.REALISTIC
    Ts = R["sample_time"]
    r = pl.simulate(params=pi_plant, model=SET1, t_end=1.0, sample_time=Ts, delay_samples=1,
                    sensor=R["sensor"], amplifier=R["amplifier"], initial=REST, warn=False)
    assert not r.diverged
    v, _ = pi_plant.response(r.u)          # v after each level u[k] is applied
    a = math.exp(-Ts / pi_plant.tau)
    x = np.empty(r.u.size + 1)
    x[0] = 0.0
    for k in range(r.u.size):
        x[k + 1] = a * x[k] + (1.0 - a) * v[k]
    assert np.max(np.abs(r.y - x[:-1])) < 1e-9
    # h reports d_p u - v with the controller model's d_p (what h_hat estimates)
    assert np.max(np.abs(r.h[1:] - (SET1.d_p * r.u[:-1] - v[:-1]))) < 1e-9
    # the plays did move: the plant is hysteretic on this run
    assert np.ptp(SET1.d_p * r.u - v) > 5.0


def test_pi_plant_plays_are_exact_along_the_amplifier_lag(pi_plant):
    """With an amplifier bandwidth the output moves monotonically within each sample: the
    plays after each sample are play_exact of the outputs at the samples' ends."""
    amp = pl.Amplifier(u_min=-150.0, u_max=150.0, slew_V_per_ms=5.0, bandwidth_hz=300.0)
    stage = digital.SampledPlant(pi_plant, 1e-4, 0, amplifier=amp, n_samples=10,
                                 model=SET1)
    cmd = 100.0 * np.sin(np.linspace(0.0, 6.0 * np.pi, 900)) * np.linspace(1.0, 0.3, 900)
    ends, plays = [], []
    for c in cmd:
        stage.apply(c)
        ends.append(stage.ps[DK.PS_U_A])
        plays.append(stage.plays)
    ends, plays = np.array(ends), np.array(plays)
    assert np.ptp(ends) > 50.0 and np.any(ends != np.round(ends, 6))
    for i, th in enumerate(pi_plant.thresholds):
        assert np.array_equal(plays[:, i], play_exact(ends, th))


def test_pi_plant_with_one_play_at_zero_threshold_is_the_linear_bouc_wen_plant():
    """PI (r = 0, w = d_p) and Bouc-Wen with A_bw = 0 are both v = d_p u: the same loop,
    realistic condition (delay, converters, modes, creep, noise), to the last digits."""
    lin_bw = SET1._replace(A_bw=0.0)
    lin_pi = PrandtlIshlinskii(thresholds=(0.0,), weights=(SET1.d_p,), tau=SET1.tau)
    opts = dict(digital.REALISTIC, model=SET1, t_end=1.0, initial=REST, warn=False)
    a = pl.simulate(params=lin_bw, **opts)
    b = pl.simulate(params=lin_pi, **opts)
    assert np.max(np.abs(a.y - b.y)) <= 1e-12 * np.max(np.abs(a.y))
    assert np.array_equal(a.u_cmd, b.u_cmd) or np.max(np.abs(a.u_cmd - b.u_cmd)) < 1e-9


def test_pi_plant_sampled_loop_approaches_the_continuous_general_path(pi_plant):
    """The paper's gains, no delay, ideal converters: as Ts falls from 1e-5 to 1e-6 s the
    sampled loop on the PI plant approaches simulate()'s continuous trajectory (ode5)."""
    t_end = 0.5
    cont = pl.simulate(params=pi_plant, model=SET1, t_end=t_end, dt=1e-6, record_dt=1e-5,
                       warn=False)
    errs = []
    for Ts in (1e-5, 1e-6):
        r = pl.simulate(params=pi_plant, model=SET1, t_end=t_end, sample_time=Ts,
                        delay_samples=0, gains=Gains(), warn=False)
        step = int(round(1e-5 / Ts))
        errs.append(np.max(np.abs(r.y[::step] - cont.y)))
    assert errs[1] < 0.2 * errs[0]
    assert errs[1] < 1e-3


def test_pi_plant_runs_every_baseline_and_refuses_what_it_cannot_have(pi_plant):
    opts = dict(digital.REALISTIC, params=pi_plant, model=SET1, t_end=0.3, warn=False)
    for kind in ("pi", "pi-notch", "feedforward", "feedforward-pi", "corrected"):
        r = pl.simulate(controller=kind, **opts)
        assert not r.diverged and np.all(np.isfinite(r.y))
    with pytest.raises(PiezoloopError, match="delta_h"):
        pl.simulate(params=pi_plant, model=SET1, disturbance="paper", t_end=0.1,
                    sample_time=1e-4, warn=False)
    with pytest.raises(PiezoloopError, match="BoucWen"):
        pl.simulate(params=pi_plant, model=pi_plant, t_end=0.1, sample_time=1e-4, warn=False)


# --- the published law, digital -----------------------------------------------------------

def test_published_step_is_the_printed_law():
    """First samples of Controller('published') against eq. (8) and (21) by hand (the
    observer is not yet updated at k = 0; u_dot, then u = Ts u_dot)."""
    g = Gains()
    ctrl = pl.Controller("published", model=SET1, sample_time=1e-4, delay_samples=0)
    assert ctrl.gains == g
    y = 1.5
    u1 = ctrl.step(y)
    A, B, d_p = SET1.A, SET1.B, SET1.d_p
    x_d, x_d_dot = 0.0, 80.0 * 2 * math.pi * 0.1          # the paper's reference at t = 0
    h_d = ((A + g.kappa_1) * (y - x_d) + A * x_d - x_d_dot + B * d_p * 0.0) / B
    e = 0.0 - h_d
    u_dot = (-g.k_1 * math.copysign(math.sqrt(abs(e)), e) - g.k_2 * e) / SET1.A_bw
    assert u1 == pytest.approx(1e-4 * u_dot, rel=1e-12)
    assert ctrl.state[DK.CS_XI] == 0.0                      # no integral in the printed law


def test_published_sampled_loop_approaches_the_continuous_law():
    """Before it diverges, the digital published law approaches the continuous one (paper's
    gains, no delay) as Ts falls from 1e-5 to 1e-6 s."""
    t_end = 0.3
    cont = pl.simulate(1, "published", t_end=t_end, dt=1e-6, record_dt=1e-5, warn=False)
    assert not cont.diverged
    errs = []
    for Ts in (1e-5, 1e-6):
        r = pl.simulate(1, "published", t_end=t_end, sample_time=Ts, delay_samples=0,
                        warn=False)
        step = int(round(1e-5 / Ts))
        errs.append(np.max(np.abs(r.y[::step] - cont.y)))
    assert errs[1] < 0.2 * errs[0]


def test_published_digital_law_divergence_is_reported_not_raised():
    """Without amplifier limits the printed law diverges (docs/corrected-law.md); the
    result says when, with finite samples up to there."""
    r = pl.simulate(1, "published", t_end=10.0, sample_time=1e-5, delay_samples=0, warn=False,
                    bound=1e4)
    assert r.diverged and 0.0 < r.divergence.time_s < 10.0
    assert np.all(np.isfinite(r.y[:-1]))
    assert r.metrics["max_abs_error_um"] is None


def test_modes_and_creep_as_records_or_pairs_give_the_same_run():
    """``Mode(f_hz, zeta)`` and ``Creep(gain, time_constant_s)`` records and plain pairs are
    one thing: the same validated records, the same run bit for bit."""
    import piezoloop as pl
    from piezoloop.digital import _creep, _modes

    assert _modes([(1000, 0.02)]) == (pl.Mode(f_hz=1000.0, zeta=0.02),)
    assert _creep([(0.03, 10)])[0].time_constant_s == 10.0
    kw = dict(set=1, t_end=0.2, sample_time=1e-4, delay_samples=1)
    a = pl.simulate(modes=[(1000.0, 0.02)], creep=[(0.03, 10.0)], **kw)
    b = pl.simulate(modes=[pl.Mode(1000.0, 0.02)], creep=[pl.Creep(0.03, 10.0)], **kw)
    assert (a.y == b.y).all()
    c = pl.simulate(**kw)
    assert not (a.y == c.y).all()    # the mode and the creep do act


# --- the plant's record (digital.plant_record, _digital_kernels.Plant) ---------------------

@pytest.mark.parametrize("name", ["bouc-wen", "prandtl-ishlinskii", "generalized", "dahl"])
def test_the_plant_record_is_rebuilt_exactly_from_its_scalars(name):
    """The Python-facing entries form the record from ``plant_scalars`` in compiled code:
    that path gives back every field, with its type, and the one array."""
    from piezoloop.models import Dahl
    from piezoloop.models.generalized_bouc_wen import GeneralizedBoucWen

    params = {"bouc-wen": SET1, "prandtl-ishlinskii": PrandtlIshlinskii.approximating(SET1),
              "generalized": GeneralizedBoucWen.from_bouc_wen(SET1),
              "dahl": Dahl(m_p=1e-2, c_p=40.0, d_p=1e4, k_p=1e4, gamma=2e3, alpha=1.0,
                           beta=0.1)}[name]
    kw = {} if name == "dahl" else dict(modes=((1000.0, 0.02),), creep=((0.03, 10.0),))
    plant = digital.SampledPlant(params, 1e-4, 2, amplifier=digital.Amplifier(
        -150.0, 150.0, 10.0, 16, bandwidth_hz=3000.0), disturbance=pl.Disturbance(
        x_offset=0.5, x_amplitude=1.0, x_omega=300.0), n_samples=10, **kw)
    pp = plant.pp
    back = DK._plant_of.py_func(DK.plant_scalars(pp), pp.mat)
    assert back.mat is pp.mat
    for (path, typ) in DK.PLANT_SCALARS:
        a, b = pp, back
        for f in path.split("."):
            a, b = getattr(a, f), getattr(b, f)
        assert type(a) is typ and isinstance(b, typ) and a == b, path
    # the array's parts where the record says: the ZOH of the linear part, its outputs
    n = pp.n
    sys = digital.linear_plant(getattr(params, "tau", 1.0), digital._modes(kw.get("modes")),
                               digital._creep(kw.get("creep")), None)
    Phi, Gam = digital.zoh(sys, pp.dts)
    assert n == sys.nstates
    np.testing.assert_array_equal(pp.mat[:n * n].reshape(n, n), Phi)
    np.testing.assert_array_equal(pp.mat[pp.o_gam:pp.o_pos].reshape(n, 2), Gam)
    np.testing.assert_array_equal(pp.mat[pp.o_pos:pp.o_sens], np.asarray(sys.C)[0])
    assert pp.mat.size - pp.o_own == {"bouc-wen": 0, "prandtl-ishlinskii": 2 * pp.n_op,
                                      "generalized": 6, "dahl": 6}[name]
