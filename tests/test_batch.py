"""Monte Carlo and long runs (``piezoloop.batch``) against single runs.

Same seed, same table, whatever the workers, chunks or scheduler; a row is a
``simulate(solver="stiff")`` of the drawn plant with the nominal model; a
chunked long run is the one-call run. No timings (``benchmarks/run.py``).
"""

import numpy as np
import pytest

import piezoloop as pl
from piezoloop.batch import PARAM_NAMES, TABLE_DTYPE, draw_plants, monte_carlo, run_long

SMALL = dict(n_runs=10, set=1, controller="corrected", spread=0.2, seed=3, t_end=2.5)


def assert_tables_equal(a, b):
    assert a.dtype == b.dtype == TABLE_DTYPE
    for name in a.dtype.names:
        if a.dtype[name].kind == "f":
            np.testing.assert_array_equal(a[name], b[name])  # NaN == NaN here
        else:
            assert (a[name] == b[name]).all(), name


@pytest.fixture(scope="module")
def table():
    return monte_carlo(**SMALL, workers=1)


def test_draws_are_uniform_around_nominal_and_seeded():
    nominal = pl.TABLE_I[1]
    a = draw_plants(nominal, 2000, 0.2, seed=7)
    assert a.shape == (2000, 5)
    ratio = a / nominal.to_array()
    assert ratio.min() >= 0.8 and ratio.max() <= 1.2
    assert ratio.min() < 0.81 and ratio.max() > 1.19
    np.testing.assert_array_equal(a, draw_plants(nominal, 2000, 0.2, seed=7))
    np.testing.assert_array_equal(a[:10], draw_plants(nominal, 10, 0.2, seed=7))
    assert not np.array_equal(a, draw_plants(nominal, 2000, 0.2, seed=8))


@pytest.mark.parametrize("workers, chunk_size", [(2, None), (2, 3), (3, 1)])
def test_same_seed_same_table_whatever_the_workers(table, workers, chunk_size):
    assert_tables_equal(table, monte_carlo(**SMALL, workers=workers, chunk_size=chunk_size))


@pytest.mark.parametrize("scheduler", ["threads", "synchronous"])
def test_dask_schedulers_give_the_same_table(table, scheduler):
    assert_tables_equal(table, monte_carlo(**SMALL, scheduler=scheduler, workers=2, chunk_size=4))


def test_dask_distributed_client_gives_the_same_table(table):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        assert_tables_equal(table, monte_carlo(**SMALL, scheduler=client, chunk_size=4))


@pytest.mark.parametrize("k", [0, 7])
def test_row_equals_single_simulate(table, k):
    row = table[k]
    params = pl.PlantParams(*(float(row[name]) for name in PARAM_NAMES))
    r = pl.simulate(set=1, controller="corrected", t_end=SMALL["t_end"], solver="stiff",
                    params=params, model=pl.TABLE_I[1], rtol=1e-6, atol=1e-6, record_dt=1e-4,
                    warn=False)
    assert bool(row["diverged"]) == r.metrics["diverged"]
    for key in ("max_abs_error_um", "max_abs_u_V", "max_abs_udot_V_per_s"):
        assert row[key] == r.metrics[key], key
    assert row["rms_error_um"] == pytest.approx(r.metrics["rms_error_um"], rel=1e-12)
    assert row["steps"] == r.stats["steps"]
    assert row["controller"] == "corrected" and row["set"] == 1 and row["run"] == k


@pytest.mark.parametrize("set_number, controller, disturbance, spread", [
    (1, "corrected", "none", 0.2), (2, "corrected", "paper", 0.3), (3, "published", "none", 0.1),
    (4, "corrected", "paper", 0.4), (1, "open-loop", "none", 0.2)])
def test_metrics_only_grid_scores_what_the_recorded_grid_scores(set_number, controller,
                                                                disturbance, spread):
    """The metrics-only grid (no record: it evaluates the law only where it can raise
    max |u_dot|) gives the metrics, bit for bit, of the same kernel recording every point
    (which evaluates it everywhere), and max |u_dot| is the recorded u_dot's maximum."""
    from piezoloop import _kernels as K
    sc = pl.make_scenario(set_number, controller, disturbance, warn=False)
    P = sc.loop()
    t_end, dt_rec = 3.0, 1e-4
    n = int(round(t_end / dt_rec)) + 1
    for plant in draw_plants(sc.plant, 6, spread, seed=set_number):
        scores = []
        for rows in (0, n):
            rec = np.empty(rows), np.empty((rows, K.N_STATE)), np.empty((rows, K.N_OUT))
            sc_k, counters = np.zeros(5), np.zeros(4)
            n_pts, status, _ = K.integrate_stiff(
                sc.initial.to_state(), 0.0, t_end, dt_rec, n, 1e-6, 1e-6, 1e-6, t_end,
                10_000_000, P._replace(plant=K.bouc_wen_record(*plant)), sc.law, 1e6, 2.0,
                *rec, np.empty(K.N_STATE), counters, sc_k)
            scores.append(sc_k)
        np.testing.assert_array_equal(scores[0], scores[1])
        if status == K.STATUS_OK:
            assert scores[1][4] == np.max(np.abs(rec[2][:n_pts, K.O_U_DOT]))
            assert scores[1][4] > 0.0 or controller == "open-loop"


def test_table_columns(table):
    assert len(table) == SMALL["n_runs"]
    assert not table["diverged"].any() and np.isnan(table["diverged_at_s"]).all()
    assert (table["max_abs_error_um"] > 0).all()
    np.testing.assert_array_equal(
        np.column_stack([table[n] for n in PARAM_NAMES]),
        draw_plants(pl.TABLE_I[1], SMALL["n_runs"], 0.2, SMALL["seed"]))


def test_zero_spread_is_the_nominal_run():
    tab = monte_carlo(n_runs=2, t_end=2.5, spread=0.0, workers=1)
    r = pl.simulate(t_end=2.5, solver="stiff", rtol=1e-6, atol=1e-6)
    assert tab["max_abs_error_um"][0] == tab["max_abs_error_um"][1] == r.metrics["max_abs_error_um"]


def test_divergent_runs_are_reported():
    tab = monte_carlo(n_runs=3, controller="published", t_end=2.0, spread=0.1, workers=1)
    assert tab["diverged"].all()
    assert np.isnan(tab["max_abs_error_um"]).all() and (tab["diverged_at_s"] < 2.0).all()


def test_bad_arguments_raise():
    with pytest.raises(TypeError):
        monte_carlo(n_runs=2, t_end=1.0, no_such_option=1)
    with pytest.raises(pl.PiezoloopError):
        monte_carlo(n_runs=2, spread=1.5)
    with pytest.raises(pl.PiezoloopError):
        monte_carlo(n_runs=0)
    with pytest.raises(pl.PiezoloopError):
        monte_carlo(n_runs=2, t_end=1.0, scheduler=object())


@pytest.mark.parametrize("solver", ["ode5", "stiff"])
def test_chunked_long_run_equals_one_call(solver):
    kw = dict(set=1, controller="corrected", disturbance="paper", t_end=1.2, dt=1e-4,
              solver=solver, record_dt=1e-3)
    one = pl.simulate(**kw)
    long = run_long(**kw, chunk_s=0.25, progress=False)
    assert long.stats["chunks"] == 5
    np.testing.assert_allclose(long.t, one.t, rtol=0, atol=1e-12)
    tol = 1e-9 if solver == "ode5" else 1e-5   # stiff: the step sequence restarts per chunk
    np.testing.assert_allclose(long.y, one.y, rtol=0, atol=tol)
    np.testing.assert_allclose(long.u, one.u, rtol=0, atol=tol)
    assert long.metrics["max_abs_error_um"] == pytest.approx(one.metrics["max_abs_error_um"],
                                                              abs=tol)


def test_long_run_reports_divergence():
    r = run_long(controller="published", t_end=2.0, record_dt=1e-2, chunk_s=0.5, progress=False)
    assert r.diverged and r.divergence.time_s < 2.0 and r.t[-1] <= r.divergence.time_s


# --- the sampled-data loop and corner studies through monte_carlo --------------------------

def test_sampled_monte_carlo_rows_are_the_sampled_simulations():
    """Row k is pl.simulate of drawn plant k on the realistic digital loop, whatever the workers."""
    from piezoloop import digital
    kw = dict(n_runs=3, set=1, spread=0.2, seed=5, t_end=2.5, **digital.REALISTIC)
    one = pl.monte_carlo(workers=1, **kw)
    two = pl.monte_carlo(workers=2, chunk_size=1, **kw)
    for name in one.dtype.names:  # NaN where a metric is undefined: compare NaN as equal
        nan_ok = one.dtype[name].kind == "f"
        assert np.array_equal(one[name], two[name], equal_nan=nan_ok), name
    nominal = pl.TABLE_I[1]
    for k in range(3):
        plant = pl.PlantParams(*(one[k][name] for name in pl.PlantParams._fields))
        r = pl.simulate(params=plant, model=nominal, t_end=2.5, warn=False, **digital.REALISTIC)
        assert one[k]["max_abs_error_um"] == r.metrics["max_abs_error_um"]
        assert one[k]["oscillating"] == r.metrics["oscillating"]
    assert one["set"].tolist() == [1, 1, 1]


def test_corner_draws_are_the_32_corners():
    from piezoloop.digital import corner_plants
    table = pl.monte_carlo(draw="corners", set=2, spread=0.1, t_end=2.5)
    expected = np.array([p.to_array() for p in corner_plants(pl.TABLE_I[2], 0.1)])
    got = np.column_stack([table[name] for name in pl.PlantParams._fields])
    assert len(table) == 32
    assert np.array_equal(got, expected)


def test_unknown_draw_is_refused():
    with pytest.raises(pl.PiezoloopError, match="draw"):
        pl.monte_carlo(n_runs=2, draw="sobol")


def test_a_sampled_table_says_where_no_limit_cycle_was_measured():
    """t_end shorter than the metric window: the runs report None, the table says unmeasured."""
    from piezoloop import digital
    kw = dict(n_runs=2, set=1, spread=0.2, seed=5, **digital.REALISTIC)
    short = pl.monte_carlo(t_end=1.0, **kw)      # the window starts at 2 s
    assert not short["limit_cycle_measured"].any()
    assert np.isnan(short["limit_cycle_um"]).all() and not short["oscillating"].any()
    long = pl.monte_carlo(t_end=2.5, **kw)
    assert long["limit_cycle_measured"].all() and np.isfinite(long["limit_cycle_um"]).all()
