"""Section V of the paper in one call: runs, open-loop loops, figures, summary."""

import math

import numpy as np
from scipy.optimize import brentq

from .params import InitialConditions, PiezoloopError
from .simulate import make_scenario, run

PAPER_PEAK_UM = 80.0
OPEN_LOOP_FREQUENCY_HZ = 0.1
OPEN_LOOP_VIRGIN = InitialConditions(x=0.0, h=0.0, x_hat=0.0, h_hat=0.0, u=0.0)
"""Open-loop runs start from the demagnetised (virgin) state x = h = 0."""


def open_loop_run(plant, amplitude, periods=2, dt=1e-4, solver="ode5", set_number=None):
    """Open-loop response to ``u = amplitude sin(2 pi 0.1 t)`` over ``periods`` periods."""
    scen = make_scenario(set_number, "open-loop", "none", params=plant,
                         initial=OPEN_LOOP_VIRGIN, u_amplitude=amplitude,
                         u_frequency=OPEN_LOOP_FREQUENCY_HZ, warn=False)
    t_end = periods / OPEN_LOOP_FREQUENCY_HZ
    return run(scen, t_end=t_end, dt=dt, solver=solver)


def _last_period(result):
    period = 1.0 / OPEN_LOOP_FREQUENCY_HZ
    mask = result.t >= result.t[-1] - period - 1e-9
    return result.u[mask], result.y[mask], result.u_dot[mask]


def open_loop_amplitude(plant, peak=PAPER_PEAK_UM, dt=1e-3):
    """Voltage amplitude (V) of the 0.1 Hz sine whose steady output peaks at ``peak`` µm."""
    def excess(a):
        r = open_loop_run(plant, a, dt=dt)
        if r.diverged:
            return math.inf
        return float(np.max(_last_period(r)[1])) - peak

    lo, hi = 0.0, peak / max(abs(plant.d_p), 1e-9)
    for _ in range(60):
        val = excess(hi)
        if val > 0:
            break
        lo, hi = hi, 2.0 * hi
    else:
        raise PiezoloopError("no voltage amplitude reaches the requested peak output")
    if not math.isfinite(excess(hi)):
        # bracket the finite region first (sets outside the bounded class)
        while not math.isfinite(excess(hi)):
            hi = 0.5 * (lo + hi)
    return brentq(excess, lo + 1e-12, hi, xtol=1e-6)


def loop_width(u, y, u_dot, n_grid=2001):
    """Largest vertical gap (µm) between the rising and falling branches of (u, y)."""
    rising = u_dot > 0
    falling = u_dot < 0
    if rising.sum() < 2 or falling.sum() < 2:
        raise PiezoloopError("the input never reverses: no hysteresis loop to measure")
    ur, yr = u[rising], y[rising]
    uf, yf = u[falling], y[falling]
    lo = max(ur.min(), uf.min())
    hi = min(ur.max(), uf.max())
    grid = np.linspace(lo, hi, n_grid)
    o_r = np.argsort(ur)
    o_f = np.argsort(uf)
    gap = np.interp(grid, uf[o_f], yf[o_f]) - np.interp(grid, ur[o_r], yr[o_r])
    return float(np.max(np.abs(gap)))


def open_loop_row(plant, set_number=None, dt=1e-4):
    """The open-loop row of metrics.json, plus the run for plotting."""
    amp = open_loop_amplitude(plant)
    res = open_loop_run(plant, amp, dt=dt, set_number=set_number)
    u, y, u_dot = _last_period(res)
    width = loop_width(u, y, u_dot)
    peak = float(np.max(y))
    row = {"set": set_number, "voltage_amplitude_V": float(amp), "loop_width_um": width,
           "loop_width_ratio": width / peak, "peak_output_um": peak}
    return row, res
