"""One quantity, one name: the metric keys of every front door, collected and compared.

docs/STYLE (Naming): "the same quantity has the same name everywhere (a metric is
``max_abs_error_um`` in ``simulate``, in ``monte_carlo`` and in the benchmark rows)". The keys
are read off real calls (short runs; the letters' metric functions on small synthetic
trajectories), put through the spellings one quantity has had (:data:`SPELLINGS`), and every
quantity must come out under one key.
"""

import re
from types import SimpleNamespace

import numpy as np
import pytest

import piezoloop as pl

SPELLINGS = (
    # (a spelling seen for a quantity, its one name): the tracking error y - y_d (or x - x_d)
    (r"(?<![a-z])e(?=_)", "error"),          # max_abs_e_um, rms_e_um (letters/mpc.py before)
    (r"tracking_error", "error"),            # max_abs_tracking_error_um (letters/finite_time.py)
    (r"^max_error", "max_abs_error"),        # max_error_um (the benchmark rows before issue 16)
    (r"^max_err_", "max_abs_error_"),
    (r"^rms_err_", "rms_error_"),
    (r"u_dot", "udot"),                      # max_abs_u_dot_V_per_s against max_abs_udot_V_per_s
)


def quantity(key):
    """The quantity a key names, whatever its spelling."""
    for pattern, name in SPELLINGS:
        key = re.sub(pattern, name, key)
    return key


@pytest.fixture(scope="module")
def keys():
    from piezoloop import benchmark_suite as S
    from piezoloop.letters import finite_time, mpc
    from piezoloop.signals import Sine

    continuous = pl.simulate(set=1, t_end=0.05)
    sampled = pl.simulate(set=1, t_end=0.05, sample_time=1e-4)
    baseline = pl.simulate(set=1, controller="pi", t_end=0.05, sample_time=1e-4)
    table = pl.monte_carlo(n_runs=2, set=1, t_end=0.05, seed=0)
    case = S.Case("s", Sine(10.0, 1.0), 3.0, "sine", 1.0)
    t = np.arange(0.0, 3.0, 1e-3)
    y_d = case.signal.evaluate(t)[0]
    row_run = SimpleNamespace(t=t, y=y_d + 0.8, y_d=y_d, u=np.zeros_like(t), metrics={},
                              divergence=None)
    n = t.size
    trajectory = mpc.Trajectory(t, np.ones((n, 5)), np.ones((n, 6)), np.zeros(0), 0)
    return {
        "simulate": set(continuous.metrics),
        "sampled loop": set(sampled.metrics),
        "baseline (sampled loop)": set(baseline.metrics),
        "monte_carlo": set(table.dtype.names),
        "benchmark rows": set(S.row_metrics(case, row_run)),
        "letters/mpc": set(mpc.metrics(trajectory)),
        "letters/finite_time": set(finite_time.metrics(t, np.ones((n, 7)), np.ones((n, 7)), 0)),
    }


def test_every_quantity_has_one_name_across_the_front_doors(keys):
    names = {}
    for source, ks in keys.items():
        for k in ks:
            names.setdefault(quantity(k), {}).setdefault(k, []).append(source)
    several = {q: spellings for q, spellings in names.items() if len(spellings) > 1}
    assert not several, several


@pytest.mark.parametrize("name", ["max_abs_error_um", "rms_error_um"])
def test_the_tracking_error_is_named_alike_in_each_source(keys, name):
    for source, ks in keys.items():
        assert name in ks, (source, sorted(ks))


def test_the_spellings_fold_only_the_tracking_error_and_u_dot():
    """Different quantities stay apart: an observer error, a fit residual, a time."""
    assert quantity("max_abs_e_um") == quantity("max_abs_tracking_error_um") \
        == quantity("max_error_um") == "max_abs_error_um"
    assert quantity("max_abs_u_dot_V_per_s") == "max_abs_udot_V_per_s"
    for other in ("max_abs_observer_error_x_um", "rmse_um", "max_abs_eps_1_um",
                  "rhs_evaluations", "t_max_abs_u_s", "max_abs_error_pct_stroke"):
        assert quantity(other) == other
