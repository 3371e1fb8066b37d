"""Identification: recovery of known parameters from seeded synthetic data (issue 4).

The contract: from 10 s of 10 kHz data simulated with Table I sets 1 to 3
and 10 nm RMS sensor noise, every parameter within 1 % of the truth from
three seeds of the global stage; held-out NRMSE below 0.1 %; the corrected
controller on the identified parameters, the plant keeping the true ones,
tracks within 0.01 µm without disturbance.
"""

import inspect
import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

import piezoloop
from piezoloop import TABLE_I, PiezoloopError, PlantParams, load_params
from piezoloop.excite import excitation, simulate_response
from piezoloop.identification import (
    _foh_lag, _Projection, count_reversals, fit_metrics, identify,
    simulate_model,
)
from piezoloop.io import save_toml

NOISE_UM = 0.01
DATA_SEED = 20260414
SETS = (1, 2, 3)
SEEDS = (0, 1, 2)


def rel_error(p_hat, p_true):
    """Per-parameter error relative to the truth; G_bw = 0 (set 2) against |B_bw|."""
    out = {}
    for k in PlantParams._fields:
        scale = abs(getattr(p_true, k))
        if scale == 0.0:
            scale = abs(p_true.B_bw)
        out[k] = abs(getattr(p_hat, k) - getattr(p_true, k)) / scale
    return out


@pytest.fixture(scope="module")
def records():
    """10 s at 10 kHz of the default experiment, per set, with 10 nm noise."""
    t, u = excitation()
    return {s: (t, u, simulate_response(t, u, TABLE_I[s], noise_um=NOISE_UM,
                                        seed=DATA_SEED + s)) for s in SETS}


@pytest.fixture(scope="module")
def results(records):
    cache = {}

    def get(set_number, seed):
        if (set_number, seed) not in cache:
            cache[set_number, seed] = identify(*records[set_number], seed=seed)
        return cache[set_number, seed]
    return get


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("set_number", SETS)
def test_recovers_table_i_within_one_percent(results, set_number, seed):
    r = results(set_number, seed)
    err = rel_error(r.params, TABLE_I[set_number])
    assert max(err.values()) < 0.01, err


@pytest.mark.parametrize("set_number", SETS)
def test_held_out_nrmse_below_a_tenth_percent(results, set_number):
    r = results(set_number, 0)
    assert r.validation_metrics is not None
    assert r.validation_metrics["n_samples"] == 20_000  # validate = 0.2 of 100 001
    assert r.validation_metrics["nrmse"] < 1e-3
    assert r.metrics["nrmse"] < 1e-3
    # the residual is the sensor noise, no more
    assert r.metrics["rmse_um"] == pytest.approx(NOISE_UM, rel=0.05)


@pytest.mark.parametrize("set_number", SETS)
def test_standard_errors_cover_the_truth(results, set_number):
    r = results(set_number, 0)
    truth = TABLE_I[set_number]
    for k in PlantParams._fields:
        se = r.standard_errors[k]
        assert 0.0 < se < math.inf
        assert abs(getattr(r.params, k) - getattr(truth, k)) < 6.0 * se + 1e-12, k


@pytest.mark.parametrize("set_number", SETS)
def test_corrected_controller_on_identified_parameters(results, set_number):
    """Plant = Table I set N, controller and observer model = the identified set."""
    r = results(set_number, 0)
    res = piezoloop.simulate(set=set_number, controller="corrected", model=r.params)
    assert not res.diverged
    assert res.metrics["max_abs_error_um"] <= 0.01
    disturbed = piezoloop.simulate(set=set_number, controller="corrected", model=r.params,
                                   disturbance="paper")
    assert not disturbed.diverged
    assert disturbed.metrics["max_abs_error_um"] <= 0.2


def test_boundedness_of_fitted_set(results):
    r = results(3, 0)
    assert r.boundedness == piezoloop.boundedness_class(r.params)
    assert r.boundedness["bounded"]


def test_offset_and_initial_hysteresis_state(records):
    """A sensor offset and a non-virgin start h(0) = -2 µm are recovered too."""
    t, u, _ = records[1]
    p = TABLE_I[1]
    y = simulate_response(t, u, p, noise_um=NOISE_UM, seed=7, h0=-2.0, x0=2.0) + 5.0
    r = identify(t, u, y, fit_h0=True, seed=0)
    assert max(rel_error(r.params, p).values()) < 0.01
    assert r.y_offset == pytest.approx(5.0, abs=1e-3)
    assert r.h0 == pytest.approx(-2.0, abs=1e-2)
    assert set(r.standard_errors) == set(PlantParams._fields) | {"y_offset", "h0"}


def test_validation_file_and_toml_round_trip(records, tmp_path):
    t, u, y = records[2]
    n = t.size // 2
    tv, uv = excitation(duration=2.0, u_max=60.0, u_min=30.0)
    yv = simulate_response(tv, uv, TABLE_I[2], noise_um=NOISE_UM, seed=3)
    r = identify(t[:n], u[:n], y[:n], validation_data=(tv, uv, yv), seed=0)
    assert r.n_fit == n
    assert r.validation_metrics["n_samples"] == tv.size
    assert r.validation_metrics["nrmse"] < 1e-3
    path = tmp_path / "p.toml"
    save_toml(r.to_toml_dict(), path)
    assert load_params(path) == r.params


def test_unknown_keywords_raise(records):
    with pytest.raises(TypeError):
        identify(*records[1], populationsize=5)


def test_docstring_names_every_keyword():
    doc = identify.__doc__
    for name in inspect.signature(identify).parameters:
        assert f"\n    {name} :" in doc or f", {name}" in doc or f"{name}," in doc, name


def test_projection_agrees_with_the_simulator(records):
    """Variable projection (h = A_bw g, FOH lag) reproduces eq. (1) and its linear part."""
    t, u, _ = records[1]
    p = TABLE_I[1]
    y = simulate_model(t, u, p, substeps=8) + 0.5
    proj = _Projection(t, u, y, fit_offset=True, fit_h0=False)
    coef, sse = proj.solve(np.array([p.B_bw, p.G_bw, math.log(p.tau)]))
    assert coef[0] == pytest.approx(p.d_p, rel=1e-6)
    assert coef[1] == pytest.approx(p.A_bw, rel=1e-6)
    assert coef[3] == pytest.approx(0.5, abs=1e-5)
    assert math.sqrt(sse / t.size) < 1e-5


def test_negative_A_bw_flips_G_in_the_projection():
    """h = A_bw g with G' = G_bw sign(A_bw): the projection handles A_bw < 0."""
    t, u = excitation(duration=2.0, rate=2000.0, u_max=50.0, u_min=20.0)
    p = PlantParams(1.0, -0.3, 0.01, 0.004, 1e-3)
    y = simulate_model(t, u, p, substeps=8)
    proj = _Projection(t, u, y, fit_offset=False, fit_h0=False)
    coef, sse = proj.solve(np.array([p.B_bw, -p.G_bw, math.log(p.tau)]))
    # 2 kHz and one RK4 step per sample for g: agreement to a few parts per million
    assert coef[1] == pytest.approx(p.A_bw, rel=1e-5)
    assert math.sqrt(sse / t.size) < 1e-4


@pytest.mark.parametrize("bad, message", [
    (lambda t, u, y: (t, u, np.where(np.arange(t.size) == 50, np.nan, y)), "non-finite"),
    (lambda t, u, y: (t[::-1].copy(), u, y), "strictly increasing"),
    (lambda t, u, y: (np.r_[t[:10], t[9], t[11:]], u, y), "strictly increasing"),
    (lambda t, u, y: (t[:50], u[:50], y[:50]), "too few samples"),
    (lambda t, u, y: (t, np.linspace(0, 10, t.size), y), "never reverses"),
    (lambda t, u, y: (t, u[:-1], y), "equal length"),
])
def test_unusable_data_is_rejected(bad, message):
    t, u = excitation(duration=1.0, rate=1000.0)
    y = u.copy()
    with pytest.raises(PiezoloopError, match=message):
        identify(*bad(t, u, y))


@pytest.mark.parametrize("kw", [dict(validate=0.95), dict(validate=-0.1), dict(substeps=0),
                                dict(workers=0), dict(global_samples=10)])
def test_bad_options_are_rejected(kw):
    t, u = excitation(duration=1.0, rate=1000.0)
    with pytest.raises(PiezoloopError):
        identify(t, u, u, **kw)


def test_count_reversals():
    assert count_reversals(np.linspace(0, 1, 100)) == 0
    assert count_reversals(np.r_[np.linspace(0, 1, 50), np.linspace(1, 0, 50)]) == 1
    # chatter below 1 % of the range is not a reversal
    ramp = np.linspace(0, 1, 1000) + 0.001 * (-1.0) ** np.arange(1000)
    assert count_reversals(ramp) == 0
    assert count_reversals(np.sin(np.linspace(0, 4 * np.pi, 1000))) == 4


def test_fit_metrics():
    y = np.array([0.0, 1.0, 2.0, 3.0])
    m = fit_metrics(y, y + 0.1)
    assert m["rmse_um"] == pytest.approx(0.1)
    assert m["nrmse"] == pytest.approx(0.1 / 3.0)
    assert m["r2"] == pytest.approx(1.0 - 0.04 / 5.0)


def test_excitation_shape():
    t, u = excitation()
    assert t.size == 100_001 and t[-1] == pytest.approx(10.0)
    assert u[0] == 0.0
    assert np.max(np.abs(u)) <= 100.0
    assert count_reversals(u[-20_000:]) > 20  # the held-out tail still reverses often
    with pytest.raises(PiezoloopError, match="f_max"):
        excitation(rate=100.0)
    with pytest.raises(PiezoloopError, match="u_min"):
        excitation(u_min=200.0)


def test_noise_needs_a_seed_and_is_reproducible():
    t, u = excitation(duration=1.0, rate=1000.0)
    with pytest.raises(PiezoloopError, match="seed"):
        simulate_response(t, u, TABLE_I[1], noise_um=0.01)
    a = simulate_response(t, u, TABLE_I[1], noise_um=0.01, seed=4)
    b = simulate_response(t, u, TABLE_I[1], noise_um=0.01, seed=4)
    np.testing.assert_array_equal(a, b)


def test_bounded_fit_stays_in_the_bounded_class(records):
    """Set 1 sits on B_bw = G_bw; the constrained fit stays inside, still within 1 %."""
    r = identify(*records[1], bounded=True, seed=0)
    assert r.boundedness["bounded"]
    assert r.params.B_bw - r.params.G_bw >= 0.0
    assert max(rel_error(r.params, TABLE_I[1]).values()) < 0.01
    assert all(0.0 < se < math.inf for se in r.standard_errors.values())


def test_data_eq_1_cannot_explain_warns():
    """Noise alone (or a constant y) fits nothing: identify says so, metrics stay finite or None."""
    t, u = excitation(duration=2.0, rate=2000.0)
    with pytest.warns(UserWarning, match="explains little"):
        r = identify(t, u, np.random.default_rng(0).normal(size=t.size))
    assert r.metrics["r2"] < 0.9
    with pytest.warns(UserWarning, match="constant"):
        r = identify(t, u, np.zeros_like(t))
    assert r.metrics["nrmse"] is None and r.metrics["r2"] is None
    assert "nrmse" not in r.to_toml_dict()["fit"]


@given(tau_over_dt=st.floats(0.3, 300.0), seed=st.integers(0, 2**16))
def test_foh_lag_is_the_linear_limit_of_the_simulator(tau_over_dt, seed):
    """With A_bw = 0 (h = 0), (1b) is the lag d_p L[u]; the FOH filter is exact for it."""
    dt = 1e-4
    tau = tau_over_dt * dt
    t = np.arange(400) * dt
    u = np.cumsum(np.random.default_rng(seed).normal(size=t.size))
    x = simulate_model(t, u, PlantParams(1.0, 0.0, 0.0, 0.0, tau), substeps=64)
    r = dt / tau
    a = math.exp(-r)
    x_foh = _foh_lag(u, a, 1.0 - (1.0 - a) / r, (1.0 - a) / r - a)
    x_foh -= x_foh[0] * a ** np.arange(t.size)  # the start transient the x0 column absorbs
    np.testing.assert_allclose(x_foh, x, atol=1e-7 * max(1.0, np.max(np.abs(u))))


@pytest.mark.parametrize("s", SETS)
def test_projection_kernels_agree_with_numpy_and_scipy(s):
    """The global stage's compiled columns and solve (``_stage_kernels``) against g from
    RK4 at 64 substeps, ``lfilter`` for the lag, and ``numpy.linalg.lstsq``."""
    from piezoloop import _stage_kernels as SK

    p = TABLE_I[s]
    t, u = excitation(duration=2.0, rate=5_000.0)
    dt = t[1] - t[0]
    r = dt / p.tau
    a = math.exp(-r)
    b0, b1 = 1.0 - (1.0 - a) / r, (1.0 - a) / r - a
    X = np.empty((t.size, 4))
    assert SK.projection_columns(u, p.B_bw, p.G_bw, 0.0, a, b0, b1, t.size, X)
    X_py = np.empty_like(X)
    SK.projection_columns.py_func(u, p.B_bw, p.G_bw, 0.0, a, b0, b1, t.size, X_py)
    np.testing.assert_allclose(X, X_py, rtol=0, atol=1e-12)
    # g = h / A_bw of (1a) with A_bw = 1 on the project's RK4 simulator, 64 substeps
    x, g = np.empty_like(t), np.empty_like(t)
    from piezoloop import _kernels as K
    K.plant_response(t, u, K.bouc_wen_record(0.0, 1.0, p.B_bw, p.G_bw, 1.0), 0.0, 0.0, 64, x, g)
    ref = np.column_stack([_foh_lag(u, a, b0, b1), -_foh_lag(g, a, b0, b1),
                           a ** np.arange(t.size), np.ones(t.size)])
    np.testing.assert_allclose(X, ref, rtol=0, atol=1e-6 * np.max(np.abs(ref[:, :2])))
    y = X @ np.array([p.d_p, p.A_bw, 0.3, -0.2]) + np.random.default_rng(s).normal(
        0.0, 0.01, t.size)
    c = np.empty(4)
    sse = SK.projection_solve(X, y, c)
    c_ref, res, *_ = np.linalg.lstsq(X, y, rcond=None)
    np.testing.assert_allclose(c, c_ref, rtol=1e-7, atol=1e-9)
    assert sse == pytest.approx(float(res[0]), rel=1e-9)
    # a dependent pair of columns: no solution, an infinite cost
    X[:, 3] = X[:, 2]
    assert SK.projection_solve(X, y, c) == math.inf


@pytest.mark.parametrize("s", SETS)
def test_local_stage_pass_agrees_with_the_rk4_simulator(s):
    """The local stage's exact-h first-order-hold pass against RK4 at 64 substeps, from a
    nonzero x0 and h0 (4e-5 µm on a ~100 µm record: v taken linear within a sample)."""
    from piezoloop import _stage_kernels as SK

    p = TABLE_I[s]
    t, u = excitation()
    out = np.empty_like(t)
    n = SK.bouc_wen_lag_response(u, p.d_p, p.A_bw, p.B_bw, p.G_bw, p.tau / (t[1] - t[0]),
                                 0.5, 0.2, out)
    assert n == t.size
    ref = simulate_model(t, u, p, h0=0.2, x0=0.5, substeps=64)
    assert np.max(np.abs(out - ref)) < 5e-5 and np.ptp(ref) > 50.0


@given(half_periods=st.integers(1, 12))
def test_count_reversals_of_a_sine(half_periods):
    u = np.sin(np.linspace(0.0, half_periods * np.pi, 50 * half_periods + 1) + 0.5 * np.pi)
    assert count_reversals(u) == half_periods - 1
    # counting can stop early: the record checks only ask whether there is a reversal
    for stop in (1, 3):
        assert count_reversals(u, stop_at=stop) == min(stop, half_periods - 1)
