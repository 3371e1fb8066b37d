"""The published law as its authors coded it (``published-as-coded``, issue 18 part 1).

* it is the printed law's kernel with ``-kappa_1`` as its kappa_1: same record, same
  trajectory bits as ``published`` with ``kappa_1 = -k``, continuous and digital;
* its right-hand side against ``tests/reference.py``, where (8) is written
  with ``(A - kappa_1)`` as in the authors' chart ``hd``;
* Section V (ode5, 1e-4 s, 10 s): no Table I set diverges under it, set 1
  with the paper's disturbances stays near Fig. 9(b)'s "about 4 µm", and the
  printed law diverges for every set;
* the linearised loop of ``piezoloop.control`` is the compiled one (eigenvalues
  of its Jacobian on the linear plant), a saddle for the printed sign and
  stable for the coded one (docs/corrected-law.md, section 4).
"""

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import _kernels as K
from piezoloop import digital
from piezoloop.control import inner_gain, linearised_loop
from piezoloop.observer import error_matrix
from piezoloop.laws import PUBLISHED, PUBLISHED_AS_CODED, PublishedAsCodedGains
from piezoloop.params import PiezoloopError

import reference as R

SETS = (1, 2, 3, 4)
FIELDS = ("t", "y", "y_d", "u", "u_dot", "x", "h", "x_hat", "h_hat", "h_d", "xi")


def _same_bits(a, b):
    return all(np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True) for k in FIELDS)


@pytest.fixture(scope="module")
def section_v():
    """Every Section V run of both published laws (ode5, 1e-4 s, 10 s)."""
    return {(c, s, d): pl.simulate(set=s, controller=c, disturbance=d, t_end=10.0, dt=1e-4,
                                   solver="ode5", warn=False)
            for c in ("published", "published-as-coded") for s in SETS
            for d in ("none", "paper")}


# --- one kernel, two paths ------------------------------------------------------------------

def test_the_coded_law_is_a_registered_law_with_the_printed_laws_gains():
    assert PUBLISHED_AS_CODED.law_id == PUBLISHED.law_id == K.LAW_PUBLISHED
    assert PublishedAsCodedGains._fields == PUBLISHED.gains._fields
    assert PublishedAsCodedGains._field_defaults == PUBLISHED.gains._field_defaults
    from piezoloop.api import CONTROLLERS
    assert CONTROLLERS["published-as-coded"] == K.LAW_PUBLISHED


@pytest.mark.parametrize("kappa", [500.0, 123.5, -40.0])
def test_record_holds_minus_kappa_as_the_printed_laws_kappa_1(kappa):
    coded = pl.make_scenario(1, "published-as-coded", "paper", kappa_1=kappa)
    printed = pl.make_scenario(1, "published", "paper", kappa_1=-kappa)
    assert coded.law == printed.law
    assert coded.loop() == printed.loop()
    assert coded.loop().gains.kappa_1 == -kappa
    assert coded.law_gains == PublishedAsCodedGains(kappa_1=kappa)


@pytest.mark.parametrize("set_number, kappa", [(1, 500.0), (3, 250.0)])
def test_coded_run_is_the_printed_run_with_minus_kappa_bit_for_bit(set_number, kappa):
    a = pl.simulate(set=set_number, controller="published-as-coded", disturbance="paper",
                    t_end=3.0, kappa_1=kappa, warn=False)
    b = pl.simulate(set=set_number, controller="published", disturbance="paper",
                    t_end=3.0, kappa_1=-kappa, warn=False)
    assert _same_bits(a, b) and a.divergence is None
    g = pl.simulate(set=set_number, controller="published-as-coded", disturbance="paper",
                    t_end=3.0, gains=PublishedAsCodedGains(kappa_1=kappa), warn=False)
    assert _same_bits(a, g)


def test_a_printed_laws_gain_type_is_refused_for_the_coded_law():
    """A PublishedGains(kappa_1=500) means (A + 500): it must not run as (A - 500)."""
    with pytest.raises(PiezoloopError, match="PublishedGains.*published-as-coded"):
        pl.make_scenario(1, "published-as-coded", gains=pl.PublishedGains())


def test_coded_law_refuses_A_bw_zero():
    with pytest.raises(PiezoloopError, match="A_bw must be nonzero for the published-as-coded"):
        pl.make_scenario(params=pl.PlantParams(1.0, 0.0, 0.0, 0.0), controller="published-as-coded")


def test_rhs_matches_the_reference_written_with_A_minus_kappa(rng):
    sc = pl.make_scenario(1, "published-as-coded", "paper", warn=False)
    P = sc.loop()
    dz, out = np.empty(6), np.empty(K.N_OUT)
    for z in rng.normal(0.0, [50.0, 5.0, 50.0, 5.0, 50.0, 0.1], size=(30, 6)):
        t = float(rng.uniform(0.0, 10.0))
        K.closed_loop_rhs(t, z, P, sc.law, dz, out)
        dz_ref, out_ref = R.closed_loop_rhs(t, z, sc.plant, sc.model, sc.gains, sc.reference,
                                            sc.disturbance, "published-as-coded")
        np.testing.assert_allclose(dz, dz_ref, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(out, out_ref, rtol=1e-10, atol=1e-9)


# --- the digital port -----------------------------------------------------------------------

def test_digital_pack_holds_minus_kappa_and_the_printed_step():
    m, g = pl.TABLE_I[1], pl.Gains()
    coded = digital.controller_pack(m, g, 1e-4, 1, None, None, law="published-as-coded")
    printed = digital.controller_pack(m, g._replace(kappa_1=-g.kappa_1), 1e-4, 1, None, None,
                                      law="published")
    assert np.array_equal(coded, printed)
    assert coded[digital.DK.CP_LAW] == digital.DK.LAW_PUBLISHED
    assert pl.Controller("published-as-coded").gains == pl.Gains()


def test_sampled_coded_run_is_the_sampled_printed_run_with_minus_kappa():
    kw = dict(set=1, disturbance="paper", t_end=3.0, sample_time=1e-4, warn=False)
    a = pl.simulate(controller="published-as-coded", **kw)
    b = pl.simulate(controller="published", kappa_1=-500.0, **kw)
    assert a.divergence is None
    for k in ("t", "y", "u", "h", "h_hat", "h_d"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k


# --- Section V --------------------------------------------------------------------------------

@pytest.mark.parametrize("disturbance", ["none", "paper"])
@pytest.mark.parametrize("set_number", SETS)
def test_no_table_I_set_diverges_under_the_coded_law(section_v, set_number, disturbance):
    r = section_v[("published-as-coded", set_number, disturbance)]
    assert r.divergence is None and not r.metrics["diverged"]
    assert np.all(np.isfinite(r.y)) and r.t[-1] == pytest.approx(10.0)
    # tracks: within 10 µm of the 80 µm reference after the transient
    assert r.metrics["max_abs_error_um"] < 10.0


@pytest.mark.parametrize("disturbance", ["none", "paper"])
@pytest.mark.parametrize("set_number", SETS)
def test_the_printed_law_diverges_for_every_set(section_v, set_number, disturbance):
    r = section_v[("published", set_number, disturbance)]
    assert r.metrics["diverged"] and r.metrics["diverged_at_s"] < 1.1
    assert r.divergence.kind == "loop"


def test_set_1_with_the_papers_disturbances_is_near_fig_9b(section_v):
    """Fig. 9(b): about 4 µm. Measured 4.96 µm max, 3.05 µm RMS over t >= 2 s (ode5,
    1e-4 s); without disturbances 1.28 µm. The printed sign diverges, the
    corrected law gets 0.043 µm: the band fails for either."""
    m = section_v[("published-as-coded", 1, "paper")].metrics
    assert 4.0 < m["max_abs_error_um"] < 6.0
    assert 4.90 < m["max_abs_error_um"] < 5.02
    assert 3.00 < m["rms_error_um"] < 3.10
    assert 1.25 < section_v[("published-as-coded", 1, "none")].metrics["max_abs_error_um"] < 1.31


# --- the linearised loop ----------------------------------------------------------------------

def _compiled_eigenvalues(params, controller):
    """Eigenvalues of the compiled loop's Jacobian (central differences) at k_1 = 0."""
    sc = pl.make_scenario(params=params, controller=controller, k_1=0.0, warn=False)
    P = sc.loop()
    z0, t = np.array([3.0, -2.0, 0.5, 0.1, 1.0, 0.0]), 0.3
    J = np.empty((6, 6))
    up, down, out = np.empty(6), np.empty(6), np.empty(K.N_OUT)
    for j in range(6):
        step = 1e-3 * max(1.0, abs(z0[j]))
        e = np.zeros(6)
        e[j] = step
        K.closed_loop_rhs(t, z0 + e, P, sc.law, up, out)
        K.closed_loop_rhs(t, z0 - e, P, sc.law, down, out)
        J[:, j] = (up - down) / (2.0 * step)
    return np.sort_complex(np.linalg.eigvals(J))


@pytest.mark.parametrize("set_number", [1, 2, 3])
def test_linearised_loop_is_the_compiled_loop_on_the_linear_plant(set_number):
    """B_bw = G_bw = 0, k_1 = 0: the loop is linear; its six eigenvalues are the two
    of (x_tilde, e), the observer's two and two zeros (h - A_bw u, xi)."""
    p = pl.TABLE_I[set_number]._replace(B_bw=0.0, G_bw=0.0)
    g = float(inner_gain(p, 15.0))
    obs = np.linalg.eigvals(error_matrix(100.0, p.A, p.B))
    for controller, kappa in (("published", 500.0), ("published-as-coded", -500.0)):
        expect = np.sort_complex(np.concatenate(
            [np.linalg.eigvals(linearised_loop(p, kappa, g)), obs, [0.0, 0.0]]))
        np.testing.assert_allclose(_compiled_eigenvalues(p, controller), expect, atol=1e-8)


@pytest.mark.parametrize("set_number", [1, 2, 3])
def test_printed_sign_is_a_saddle_and_the_coded_sign_is_stable(set_number):
    p = pl.TABLE_I[set_number]
    g = float(inner_gain(p, 15.0))
    assert 0.0 < g < -p.A                       # inverted inner sign, below |A| = 1/tau
    printed, coded = linearised_loop(p, 500.0, g), linearised_loop(p, -500.0, g)
    assert np.linalg.det(printed) == pytest.approx(-500.0 * g)
    assert np.linalg.det(coded) == pytest.approx(500.0 * g)
    assert np.trace(printed) == pytest.approx(p.A + g) and np.trace(coded) == pytest.approx(p.A + g)
    assert np.max(np.linalg.eigvals(printed).real) > 0.0
    assert np.max(np.linalg.eigvals(coded).real) < 0.0
