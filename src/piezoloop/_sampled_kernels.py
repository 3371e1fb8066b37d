"""The sampled-data driver: one compiled loop for every controller kind (issue 16).

Per sample ``t_k = k Ts`` (Flores & Rakotondrabe 2021, the plant (1a)-(1b) with the
extensions of ``docs/digital.md``)::

    y_m[k]  = ADC(c_sens s[k] + noise[k])                  (1) sensor
    u[k]    = step(cs, cp, y_m[k], level[k-1])             (2) the controller
    level_k = amplifier(delay line(u))                     (3) delay, DAC, slew, limits
    s[k+1]  = ZOH advance of the plant over [t_k, t_k+1)   (3) _digital_kernels._plant_apply

:func:`sample_loop` is the loop, written once. ``step`` is the controller's compiled step
(``_digital_kernels._controller_step`` for the laws, ``_baseline_kernels._baseline_step``
for the baselines), passed as a dispatcher argument (the QuantEcon ``newton(func, ...)``
pattern, as :mod:`piezoloop.solvers` does for its drivers); ``slots`` says which slots of
the controller's state the record's controller columns read (``R_Y_D``, ``R_U_DOT``,
``R_X_HAT``, ``R_H_HAT``, ``R_XI``, ``R_H_D``), a runtime tuple, so it costs no
specialisation.

**Why the cached entries.** numba does not cache a function compiled for a dispatcher
argument (its type is keyed by the dispatcher object: every process would compile it
again, measured: a cache miss on every run). So :func:`sample_loop` is compiled into one
two-line cached entry per step, :func:`simulate_law` and :func:`simulate_baseline`; the
Python side (``piezoloop.sampled``) picks the entry of the controller's kind. Each entry is
one specialisation, as each of the two copies of the loop was before.

**Why the entries type the steps first.** Typed for the first time from inside the
driver (a function of a dispatcher argument, compiled inside the entry), the plant's
``_plant_apply`` and the step took 2-3 times as long to compile as from a plain caller
(cold: 35 s against 10-12 s for ``_plant_apply`` alone, ``docs/digital.md`` section 9);
so each entry names them once in a branch that never runs, before the driver, and numba
compiles them there. Units: µm, V, s.
"""

import math

from numba import njit

from . import _baseline_kernels as BK
from . import _digital_kernels as DK
from ._digital_kernels import (
    PS_H, PS_LEVEL, PS_S, R_H, R_H_D, R_H_HAT, R_U, R_U_CMD, R_U_DOT, R_X, R_X_HAT, R_XI, R_Y,
    R_Y_D, R_Y_MEAS, STATUS_BOUND, STATUS_NONFINITE, STATUS_OK, _plant_apply, _plant_measure,
    _plant_output, plant_borrowed,
)
from ._jit import borrowed
from ._kernels import JIT

_DRIVER = dict(JIT, cache=False)   # compiled into each cached entry below (see the docstring)

LAW_SLOTS = (DK.CS_Y_D, DK.CS_U_DOT, DK.CS_X_HAT, DK.CS_H_HAT, DK.CS_XI, DK.CS_H_D)
"""The digital laws' state slots recorded as (y_d, u_dot, x_hat, h_hat, xi, h_d)."""
BASELINE_SLOTS = (BK.BS_Y_D, BK.BS_U_DOT, BK.BS_W, BK.BS_H_FF, BK.BS_XI, BK.BS_C)
"""A baseline's: (y_d, u_dot, the compensator's target w, its model's h_hat, the PI
integral, the PI output c) in the record's (y_d, u_dot, x_hat, h_hat, xi, h_d) columns."""


@njit(**_DRIVER)
def sample_loop(step, slots, n_samples, cs, cp, ps, pp, noise, bound, rec):
    """Closed sampled-data loop over ``n_samples`` samples; one record column per sample.

    Parameters
    ----------
    step : dispatcher
        ``u = step(cs, cp, y_m, u_applied)``: the controller's compiled step.
    slots : tuple of 6 int
        The slots of ``cs`` recorded in the columns ``R_Y_D``, ``R_U_DOT``, ``R_X_HAT``,
        ``R_H_HAT``, ``R_XI``, ``R_H_D`` (:data:`LAW_SLOTS`, :data:`BASELINE_SLOTS`).
    n_samples : int
    cs, cp : ndarray
        The controller's state (updated in place) and pack.
    ps : ndarray; pp : Plant
        The plant's state (updated in place, ``_digital_kernels.PS_*``) and record
        (``_digital_kernels.Plant``).
    noise : ndarray
        Sensor noise per sample, µm.
    bound : float
        ``|y|``, ``|u|`` or ``|h|`` beyond it stops the run (µm, V).
    rec : ndarray (N_REC, n_samples)
        The record: row ``R_*`` is one quantity over the samples (each a contiguous
        array, as the :class:`~piezoloop.result.Result`'s columns), written sample by
        sample.

    Returns
    -------
    (int, int)
        Rows written and the status (``STATUS_OK``, ``STATUS_NONFINITE``, ``STATUS_BOUND``).

    Notes
    -----
    (1) The sensor reads the sensed position plus ``noise[k]``; (2) the controller's step,
    told the level applied over the last sample; (3) unless the run stopped, the command
    enters the plant's delay line, the command issued ``delay`` samples ago passes the
    amplifier and the plant advances over the sample (``_plant_apply``).
    ``digital.SampledPlant`` and ``Controller.step`` call the same functions, in this order.
    """
    status = STATUS_OK
    n_done = 0
    s_y_d, s_u_dot, s_x_hat, s_h_hat, s_xi, s_h_d = slots
    # views without reference counts (``_jit.borrowed``): no locked count update around
    # the step's and the plant's uses of the arrays at every sample
    cs = borrowed(cs)
    cp = borrowed(cp)
    ps = borrowed(ps)
    pp = plant_borrowed(pp)
    noise = borrowed(noise)
    rec = borrowed(rec)
    for k in range(n_samples):
        # (1) sensor
        y_true = _plant_output(ps, pp, 0)
        y_m = _plant_measure(ps, pp, noise[k])
        h = ps[PS_H]
        x = ps[PS_S]
        # (2) controller, told what was applied over the last sample
        u_cmd = step(cs, cp, y_m, ps[PS_LEVEL])
        n_done = k + 1
        if not (math.isfinite(y_true) and math.isfinite(u_cmd) and math.isfinite(h)):
            status = STATUS_NONFINITE
        elif abs(y_true) > bound or abs(u_cmd) > bound or abs(h) > bound:
            status = STATUS_BOUND
        # (3) delay line, amplifier, plant over [t_k, t_{k+1})
        level = _plant_apply(ps, pp, u_cmd) if status == STATUS_OK else ps[PS_LEVEL]
        rec[R_Y, k] = y_true
        rec[R_Y_MEAS, k] = y_m
        rec[R_Y_D, k] = cs[s_y_d]
        rec[R_U_CMD, k] = u_cmd
        rec[R_U, k] = level
        rec[R_U_DOT, k] = cs[s_u_dot]
        rec[R_H, k] = h
        rec[R_X, k] = x
        rec[R_X_HAT, k] = cs[s_x_hat]
        rec[R_H_HAT, k] = cs[s_h_hat]
        rec[R_XI, k] = cs[s_xi]
        rec[R_H_D, k] = cs[s_h_d]
        if status != STATUS_OK:
            break
    return n_done, status


@njit(**_DRIVER)
def sample_steps(step, cs, cp, y, u_applied, out):
    """``out[i] = step(cs, cp, y[i], u_applied[i])`` over the arrays (a controller's
    ``steps``: a recorded measurement sequence in one call)."""
    cs, cp = borrowed(cs), borrowed(cp)   # no count updates around each step's call
    for i in range(y.shape[0]):
        out[i] = step(cs, cp, y[i], u_applied[i])


@njit(**JIT)
def simulate_law(n_samples, cs, cp, ps, pp, noise, bound, rec):
    """:func:`sample_loop` with the digital laws' step (corrected, published, preview, notch)."""
    if n_samples < 0:      # never runs: types the two steps here, before the driver (below)
        DK._controller_step(cs, cp, 0.0, 0.0)
        _plant_apply(ps, pp, 0.0)
    return sample_loop(DK._controller_step, LAW_SLOTS, n_samples, cs, cp, ps, pp, noise, bound,
                       rec)


@njit(**JIT)
def simulate_baseline(n_samples, cs, cp, ps, pp, noise, bound, rec):
    """:func:`sample_loop` with the baselines' step (pi, pi-notch, feedforward, feedforward-pi)."""
    if n_samples < 0:      # never runs: types the two steps here, before the driver
        BK._baseline_step(cs, cp, 0.0, 0.0)
        _plant_apply(ps, pp, 0.0)
    return sample_loop(BK._baseline_step, BASELINE_SLOTS, n_samples, cs, cp, ps, pp, noise,
                       bound, rec)


@njit(**JIT)
def baseline_steps(cs, cp, y, u_applied, out):
    """:func:`sample_steps` with the baselines' step (the laws': ``controller_steps``)."""
    sample_steps(BK._baseline_step, cs, cp, y, u_applied, out)


# Last step of the import: drop this module's cached kernels if its sources changed.
from . import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
