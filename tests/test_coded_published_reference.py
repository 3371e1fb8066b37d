"""The published law as coded over its 10 s realistic run: the bound a reference can show.

``tests/test_digital_reference.py`` compares ``published-as-coded`` with the reference loop
over 0.2 s only: its loop amplifies rounding (a 1e-13 change of its own initial ``h_hat``
grows to 1e-4 V in 0.5 s), so the library and any rounding-level twin of it, the reference
included, part at about 0.5 s (the first sample beyond 1e-9 µm: 5089 for the reference,
3375-4378 for the twins below) and
an ADC code flips soon after. Over the study's 10 s no trajectory bound of the 1e-9 kind
exists, but one can be shown against the library's own twins: the same loop started with
``h_hat`` moved by 1e-14 ... 1e-12 µm (8 twins), which differ from each other only by
rounding-level changes, as the reference does. What holds (measured, set 1,
``digital.REALISTIC``):

* the reference parts from the library no earlier than the twins do (sample 5089; the
  twins 3375-4378) and, over 10 s, stays as close as the twins stay (y within 0.011 µm; the
  twins 0.0096-0.0124 µm);
* each study metric of the reference lies within the twins' scatter, 1.6 sigma at most
  (max |e| 1.23603 against 1.23492 +- 0.00087 µm, RMS 0.720231 against 0.72020 +-
  0.00011 µm, max |u| 94.679 against 94.666 +- 0.009 V, the limit-cycle line 1.08e-4
  against 1.13e-4 +- 0.11e-4 µm); asserted within 4 sigma;
* so the metrics agree to the digits the loop itself keeps: max |e| and RMS to 3-4 digits
  (2.3e-4 and 5e-5 relative), max |u| to 1.5e-4, the limit line to 5 %.
"""

import numpy as np
import pytest

import piezoloop as pl
from piezoloop import digital

import test_digital_reference as TD

METRICS = ("max_abs_error_um", "rms_error_um", "max_abs_u_V", "limit_cycle_um")
NUDGES = (1e-14, -1e-14, 1e-13, -1e-13, 3e-13, -3e-13, 1e-12, -1e-12)


def _first_parting(a, b, atol=1e-9):
    far = np.nonzero(np.abs(a - b) > atol)[0]
    return int(far[0]) if far.size else a.size


def test_coded_published_10_s_reference_is_as_close_as_the_librarys_own_twins():
    kw = dict(digital.REALISTIC)
    lib = pl.simulate(set=1, controller="published-as-coded", t_end=10.0, **kw)
    ic = lib.scenario.initial
    twins = [pl.simulate(set=1, controller="published-as-coded", t_end=10.0,
                         initial=ic._replace(h_hat=ic.h_hat + d), **kw) for d in NUDGES]
    rows = TD.reference_loop(lib.scenario, lib.t.size)
    mine = TD.reference_metrics(rows, TD.y_d_of(rows), 2.0)
    # the first 0.2 s are the same to rounding (test_digital_reference's comparison)
    assert np.abs(lib.y - rows[:, 1])[:2000].max() <= 1e-9
    # the reference parts no sooner than the twins, and stays as close as they stay
    parting = [_first_parting(lib.y, tw.y) for tw in twins]
    assert _first_parting(lib.y, rows[:, 1]) >= 0.5 * min(parting)
    spread = max(np.abs(lib.y - tw.y).max() for tw in twins)
    assert 1e-3 < spread < 0.05
    assert np.abs(lib.y - rows[:, 1]).max() <= 2.0 * spread
    # each metric within the scatter of the library and its twins
    for key in METRICS:
        ens = np.array([lib.metrics[key]] + [tw.metrics[key] for tw in twins])
        assert abs(mine[key] - ens.mean()) <= 4.0 * ens.std(ddof=1), (key, mine[key], ens)
    # which is the 3-4 digits the loop keeps
    for key, rel in (("max_abs_error_um", 2e-3), ("rms_error_um", 5e-4),
                     ("max_abs_u_V", 1e-3), ("limit_cycle_um", 0.3)):
        assert mine[key] == pytest.approx(lib.metrics[key], rel=rel), key
