"""The one sampled-data driver, its one builder, one Result and one Controller protocol
(issue 16).

Every controller kind runs ``_sampled_kernels.sample_loop`` with its own step. Checked
against two independent routes, both closed in Python from the public blocks:
(a) ``digital.SampledPlant`` and ``pl.Controller(kind).step``, the loop a user closes by
hand; (b) the same loop with the step's readable reference, its ``.py_func``.
Units: µm, V, s.
"""

import math

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import _baseline_kernels as BK
from piezoloop import _digital_kernels as DK
from piezoloop import _sampled_kernels as SK
from piezoloop import digital, sampled

KINDS = sampled.KINDS
R = digital.REALISTIC
T_END = 0.05                       # 500 samples at 10 kHz
SHORT = {"published": 0.02, "published-as-coded": 0.02}   # they diverge (slowly)


def _run(kind, t_end):
    return pl.simulate(1, kind, t_end=t_end, metrics_from=0.0, warn=False, **R)


def _by_hand(kind, t_end, py_func=False):
    """The same run closed in Python: SampledPlant.measure / Controller.step / apply."""
    sc = sampled.make_sampled_scenario(1, kind, warn=False, **R)
    ctrl = sampled.controller_for(sc)
    n = int(round(t_end / sc.sample_time)) + 1
    stage = digital.SampledPlant(sc.plant, sc.sample_time, sc.delay_samples,
                                 amplifier=sc.amplifier, sensor=sc.sensor, modes=sc.modes,
                                 creep=sc.creep, n_samples=n, model=sc.model)
    step = ctrl.step
    if py_func:
        py = (DK._controller_step if ctrl.family == "digital" else BK._baseline_step).py_func

        def step(y, u_applied):
            return py(ctrl.state, ctrl.pack, y, u_applied)
    y, u_cmd, y_meas = np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        y[k] = stage.position
        y_meas[k] = stage.measure()
        u_cmd[k] = step(y_meas[k], stage.applied)
        stage.apply(u_cmd[k])
    return y, y_meas, u_cmd, ctrl


@pytest.mark.parametrize("kind", KINDS)
def test_the_one_driver_equals_the_loop_closed_by_hand(kind):
    t_end = SHORT.get(kind, T_END)
    r = _run(kind, t_end)
    assert isinstance(r, pl.Result) and r.sampled and not r.diverged
    y, y_meas, u_cmd, ctrl = _by_hand(kind, t_end)
    assert r.t.shape == y.shape
    np.testing.assert_allclose(r.y, y, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.y_meas, y_meas, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.u_cmd, u_cmd, rtol=0, atol=1e-9)
    assert r.faults == ctrl.faults == 0


@pytest.mark.parametrize("kind", ["corrected", "corrected-notch", "pi-notch", "feedforward-pi"])
def test_the_one_driver_equals_the_steps_readable_reference(kind):
    """The compiled step against its .py_func in the same Python loop: round-off only."""
    r = _run(kind, 0.02)
    y, _, u_cmd, _ = _by_hand(kind, 0.02, py_func=True)
    np.testing.assert_allclose(r.y, y, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(r.u_cmd, u_cmd, rtol=1e-6, atol=1e-9)


def test_the_record_columns_are_the_controller_state_slots_of_its_kind():
    """A baseline's target w, model state, PI integral and output land in x_hat, h_hat, xi,
    h_d; the law's its observer, integral and h_d: read back from the last step's state."""
    for kind in ("corrected", "feedforward-pi"):
        r = _run(kind, 0.01)
        _, _, _, ctrl = _by_hand(kind, 0.01)
        slots = SK.LAW_SLOTS if ctrl.family == "digital" else SK.BASELINE_SLOTS
        last = [r.y_d[-1], r.u_dot[-1], r.x_hat[-1], r.h_hat[-1], r.xi[-1], r.h_d[-1]]
        np.testing.assert_allclose(last, [ctrl.state[s] for s in slots], rtol=0, atol=1e-9)


def test_a_stopped_runs_columns_are_contiguous_and_end_at_its_last_sample():
    """The record holds one quantity a row (``DK.new_record``): every column of the Result
    is a contiguous array of the samples run, also when the run stopped early (the
    published law past a small bound), and the divergence reports the last sample's
    values."""
    r = pl.simulate(1, "published", t_end=0.05, warn=False, bound=2.0, **R)
    assert r.diverged and 0 < r.t.size < 501
    for name in ("y", "y_d", "u", "u_dot", "x", "h", "x_hat", "h_hat", "h_d", "xi", "y_meas",
                 "u_cmd"):
        col = getattr(r, name)
        assert col.shape == r.t.shape and col.flags.c_contiguous, name
    d = r.divergence
    assert d.time_s == r.t[-1]
    assert (d.state["y"], d.state["h"], d.state["u"]) == (r.y[-1], r.h[-1], r.u_cmd[-1])
    assert max(abs(r.y[-1]), abs(r.h[-1]), abs(r.u_cmd[-1])) > 2.0


def test_both_loops_score_the_same_metrics_under_the_same_names():
    cont = pl.simulate(1, "corrected", t_end=0.4, metrics_from=0.2, warn=False)
    samp = pl.simulate(1, "corrected", t_end=0.4, metrics_from=0.2, warn=False, **R)
    assert type(cont) is type(samp) is pl.Result
    assert set(cont.metrics) <= set(samp.metrics)
    assert not cont.sampled and cont.u_cmd is None and cont.faults is None
    for r in (cont, samp):
        e = np.abs(r.y - r.y_d)[r.t >= 0.2 - 1e-12]
        assert r.metrics["max_abs_error_um"] == pytest.approx(e.max(), rel=1e-12)
        assert r.metrics["rms_error_um"] == pytest.approx(math.sqrt(np.mean(e ** 2)), rel=1e-12)
    assert {"y_meas_um", "u_cmd_V"} <= set(samp.columns()) and "u_cmd_V" not in cont.columns()


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_is_one_protocol(kind):
    opts = {"notch_hz": 1000.0} if kind == "corrected-notch" else {}
    ctrl = pl.Controller(kind, **opts)
    assert isinstance(ctrl, pl.SampledController)
    assert ctrl.kind == kind and ctrl.family in ("digital", "baseline")
    ys = 0.5 * np.sin(np.linspace(0.0, 3.0, 40))
    one = [ctrl.step(float(y)) for y in ys]
    state_after = ctrl.state.copy()
    ctrl.reset()
    many = ctrl.steps(ys)
    np.testing.assert_array_equal(many, one)            # one compiled call = 40 calls
    np.testing.assert_array_equal(ctrl.state, state_after)
    ctrl.reset()
    assert ctrl.step(float(ys[0])) == one[0] and ctrl.time == pytest.approx(ctrl.sample_time)
    ctrl.reset()
    assert ctrl.kernel(ctrl.state, ctrl.pack, float(ys[0]), math.nan) == one[0]


def test_the_factory_refuses_what_no_kind_takes():
    with pytest.raises(pl.PiezoloopError, match="pi-notch"):
        pl.Controller("pid")
    with pytest.raises(TypeError):
        pl.Controller("pi", kappa_1=1.0)
    with pytest.raises(TypeError):
        pl.Controller("corrected", crossover_hz=10.0)
    with pytest.raises(TypeError, match="digital law"):
        pl.simulate(1, "pi", t_end=0.01, sample_time=1e-4, kappa_1=1.0)
    with pytest.raises(TypeError, match="baseline"):
        pl.simulate(1, "corrected", t_end=0.01, sample_time=1e-4, crossover_hz=10.0)
    with pytest.raises(pl.PiezoloopError, match="steps takes"):
        pl.Controller("pi").steps(np.zeros((2, 2)))


def test_sampled_result_is_a_deprecated_name():
    with pytest.warns(DeprecationWarning, match="Result"):
        sampled.SampledResult
