"""One Result for every loop: the recorded trajectory, its metrics, where a run stopped.

The continuous loop (``api.run``) and the sampled-data loop (``sampled.simulate_sampled``)
both return a :class:`Result`; the sampled loop fills the fields that exist only there
(``y_meas``, ``u_cmd``, ``faults``) and adds the limit-cycle metrics. Both score the same
metrics under the same names (:func:`compute_metrics`). This module sits below both
loops and imports neither. Units: µm, V, s.
"""

from dataclasses import dataclass, field

import numpy as np

METRICS_FROM_S = 2.0
"""Tracking metrics ignore the transient before this time (core contract)."""


@dataclass(frozen=True)
class Divergence:
    """Where and why a run stopped early.

    Attributes
    ----------
    time_s : float
        Time reached, s.
    reason : str
    state : dict
        The state there (µm, V).
    kind : {"loop", "solver"}
        ``"loop"``: the closed loop itself left the bound (an error-controlled
        or L-stable solver agrees). ``"solver"``: the solver failed (a fixed
        step beyond its stability limit, a collapsed step, an exhausted step
        budget); it says nothing about the law.
    """

    time_s: float
    reason: str
    state: dict
    kind: str = "loop"


@dataclass(frozen=True)
class Result:
    """A recorded trajectory (µm, V, s) and its metrics, of either loop.

    Attributes
    ----------
    t, y, y_d, u, u_dot, x, h, x_hat, h_hat, h_d, xi : ndarray
        Recorded signals. ``y`` is the true position (what the metrics score). ``h_d``
        is the hysteresis state the law asks for (eq. (8) for ``published``, with
        ``A - kappa_1`` for ``published-as-coded``; ``d_p u - v_d`` for ``corrected``).
        For a Prandtl-Ishlinskii plant, which has no ``h``, ``h`` is ``d_p u - v`` with
        the controller model's ``d_p`` and the plant's lumped input ``v = sum w_i p_i``:
        the quantity ``h_hat`` estimates. In the sampled loop ``u`` is the level applied
        over [t_k, t_{k+1}) (after delay, DAC, slew and limits), and a baseline records
        its compensator's target ``w`` in ``x_hat``, its model's state in ``h_hat``, its
        PI integral in ``xi`` and the PI output in ``h_d`` (docs/baselines.md).
    metrics : dict
        The core contract (:func:`compute_metrics`); the sampled loop adds
        ``limit_cycle_um``, ``limit_cycle_hz``, ``oscillating``, ``dither_s``,
        ``sample_time_s``, ``delay_samples`` (docs/digital.md).
    divergence : Divergence or None
    stats : dict
        Solver counters (steps, rhs evaluations); ``{"solver": "sampled", "samples": n}``
        in the sampled loop.
    states : ndarray or None
        Continuous loop: every recorded state, (n, layout.size), in ``layout.names`` order.
    layout : Layout or None
        Continuous loop: the blocks of the state vector; :meth:`block` gives one by name.
    y_meas, u_cmd : ndarray or None
        Sampled loop: the ADC reading the controller received (µm) and the command it
        issued at t_k (V). None in the continuous loop.
    faults : int or None
        Sampled loop: samples whose measurement (or law) the controller did not use
        (docs/reliability.md). None in the continuous loop.
    """

    scenario: object
    t: np.ndarray
    y: np.ndarray
    y_d: np.ndarray
    u: np.ndarray
    u_dot: np.ndarray
    x: np.ndarray
    h: np.ndarray
    x_hat: np.ndarray
    h_hat: np.ndarray
    h_d: np.ndarray
    xi: np.ndarray
    metrics: dict = field(repr=False)
    divergence: Divergence | None = None
    stats: dict = field(default_factory=dict)
    states: np.ndarray | None = field(default=None, repr=False)
    layout: object = field(default=None, repr=False)
    y_meas: np.ndarray | None = field(default=None, repr=False)
    u_cmd: np.ndarray | None = field(default=None, repr=False)
    faults: int | None = None

    def block(self, name):
        """The recorded states of block ``name`` ("plant", "observer", "controller"),
        as a dict of state name -> array (µm, V); continuous loop only."""
        if self.layout is None:
            raise KeyError(f"no block {name!r}: a sampled-data run records signals, not a "
                           f"state vector of blocks")
        try:
            sl = self.layout.blocks[name]
        except KeyError:
            raise KeyError(f"no block {name!r}; blocks: {', '.join(self.layout.blocks)}") from None
        return {n: self.states[:, i] for n, i in zip(self.layout.names[sl], range(sl.start, sl.stop))}

    @property
    def sampled(self):
        """Whether this is a sampled-data run (``y_meas`` and ``u_cmd`` recorded)."""
        return self.u_cmd is not None

    @property
    def diverged(self):
        return self.divergence is not None

    @property
    def error(self):
        """Tracking error y - y_d (µm)."""
        return self.y - self.y_d

    def columns(self):
        """Named columns with units, as written to CSV / npz (the sampled loop adds
        ``y_meas_um`` and ``u_cmd_V``)."""
        cols = {"t_s": self.t, "y_um": self.y}
        if self.y_meas is not None:
            cols["y_meas_um"] = self.y_meas
        cols["y_d_um"] = self.y_d
        if self.u_cmd is not None:
            cols["u_cmd_V"] = self.u_cmd
        cols.update({"u_V": self.u, "u_dot_V_per_s": self.u_dot, "x_um": self.x,
                     "h_um": self.h, "x_hat_um": self.x_hat, "h_hat_um": self.h_hat,
                     "h_d_um": self.h_d})
        return cols


def compute_metrics(scenario, t, y, y_d, u, u_dot, divergence, metrics_from=METRICS_FROM_S):
    """The metrics of the core contract, the same names in both loops.

    ``max_abs_error_um`` and ``rms_error_um`` are ``|y - y_d|`` over
    ``t >= metrics_from``, None when the run diverged or never got there.
    ``divergence_kind`` is None, ``"loop"`` or ``"solver"`` (:class:`Divergence`).
    """
    diverged = divergence is not None
    # t is recorded in increasing order: the window is a slice (the same elements, in the
    # same order, as the mask t >= metrics_from would pick, so the same sums), which saves
    # the mask and its two gathers from the strided output columns (about 0.4 ms of 10 s)
    start = int(np.searchsorted(t, metrics_from - 1e-12, side="left"))
    if diverged or start >= t.shape[0] or scenario.controller == "open-loop":
        max_err = rms_err = None
    else:
        err = y[start:] - y_d[start:]
        max_err = float(np.max(np.abs(err)))
        rms_err = float(np.sqrt(np.mean(err * err)))
    return {
        "set": scenario.set_number,
        "controller": scenario.controller,
        "disturbance": scenario.disturbance_name,
        "diverged": diverged,
        "diverged_at_s": float(divergence.time_s) if diverged else None,
        "divergence_kind": divergence.kind if diverged else None,
        "max_abs_error_um": max_err,
        "rms_error_um": rms_err,
        "max_abs_u_V": float(np.max(np.abs(u))) if u.size else None,
        "max_abs_udot_V_per_s": float(np.max(np.abs(u_dot))) if u_dot.size else None,
    }
