"""Rows of the baselines' table recomputed from the independent reference loop (issue 16).

``tests/test_benchmark_suite.py`` checks the suite's structure and its rows against the
runs they came from; here three rows of ``benchmark_suite`` (the quick suite's rows are the
same loop and horizon as the full suite's realistic rows of set 1: ``_quick_horizon`` keeps
the sine 10 Hz's 2.5 s) are recomputed from ``tests/reference.py``'s sampled loop (stage,
converters, delay, amplifier and the controller's step, written again from
docs/digital.md and docs/baselines.md; see ``tests/test_digital_reference.py``) and the
metrics of docs/baselines.md written again from their definitions: every number within 1e-6
relative. The hysteresis ratio, a post-processing of ``(y_d, y)``, is the suite's own
function applied to the reference's trajectory.
"""

import types

import numpy as np
import pytest

from piezoloop import benchmark_suite as BS

import reference as R
from test_digital_reference import assert_same_loop, reference_loop

RTOL = 1e-6


def reference_row(r, case):
    """The row's metrics from the reference loop of the library run's scenario ``r.scenario``
    (docs/baselines.md section 4's definitions, over t >= 2 s)."""
    sc = r.scenario
    sig = types.SimpleNamespace(offset=case.signal.offset, amplitude=case.signal.amplitude,
                                frequency=case.signal.frequency, phase=case.signal.phase)
    n = int(round(case.t_end / sc.sample_time)) + 1
    rows = reference_loop(sc, n, reference=sig)
    t, y, u = rows[:, 0], rows[:, 1], rows[:, 4]
    y_d = np.array([R.reference_signal(tt, sig)[0] for tt in t])
    y_d_dot = np.array([R.reference_signal(tt, sig)[1] for tt in t])
    m = t >= 2.0 - 1e-12
    e = y[m] - y_d[m]
    amp = sc.amplifier
    q = (amp.u_max - amp.u_min) / 2 ** amp.bits
    row = {"max_abs_error_um": float(np.max(np.abs(e))),
           "rms_error_um": float(np.sqrt(np.mean(e * e))),
           "peak_voltage_V": float(np.max(np.abs(u[m]))),
           "rms_voltage_V": float(np.sqrt(np.mean(u[m] ** 2))),
           # at a rail: the DAC's top code is a step below u_max
           "saturated_pct": 100.0 * float(np.mean((u[m] >= amp.u_max - q) | (u[m] <= amp.u_min))),
           # the level moving by the slew limit's whole step
           "slew_limited_pct": 100.0 * float(np.mean(
               np.abs(np.diff(u[m])) >= amp.slew_V_per_ms * 1e3 * sc.sample_time * (1 - 1e-6)))}
    span = float(np.ptp(y_d[m]))
    row["max_abs_error_pct"] = 100.0 * row["max_abs_error_um"] / span
    row["rms_error_pct"] = 100.0 * row["rms_error_um"] / span
    row["max_abs_error_pct_stroke"] = 100.0 * row["max_abs_error_um"] / 160.0
    row["rms_error_pct_stroke"] = 100.0 * row["rms_error_um"] / 160.0
    row["limit_cycle_um"], row["limit_cycle_hz"] = R.limit_cycle_line(
        t, y - y_d, 2.0, reference_hz=case.frequency_hz)
    last = m & (t >= t[-1] - 1.0 / case.frequency_hz)
    row["hysteresis_ratio"] = BS.hysteresis_ratio(y_d[last], y[last], y_d_dot[last])
    return rows, row


@pytest.mark.parametrize("controller", ["feedforward-pi", "corrected", "corrected-notch"])
def test_quick_suite_row_equals_the_reference(controller):
    i = [c.name for c in BS.references(quick=True)].index("sine 10 Hz")
    case = BS.references(quick=True)[i]
    assert case.t_end == BS.references()[i].t_end == 2.5      # the full suite's row too
    lib_row = BS.run_task((controller, i, "realistic", 1), quick=True)
    r = BS.run_one(controller, case, "realistic", 1)
    rows, mine = reference_row(r, case)
    assert_same_loop(r, rows)
    assert mine["max_abs_error_um"] > 0.005       # a row with something in it
    for key, value in mine.items():
        assert lib_row[key] == pytest.approx(value, rel=RTOL, abs=1e-12), key
    # the 10 Hz reference's harmonics are 4 bins apart in the 4096-sample window (2.44 Hz),
    # under the 8 the bin mask needs: both remove them over the window's whole periods
    assert 10.0 < 8 * (1.0 / (4096 * 1e-4))
    lc = mine["limit_cycle_um"]
    assert lib_row["oscillating"] is (lc > 0.002 and lc > 0.1 * mine["rms_error_um"])
