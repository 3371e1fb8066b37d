"""Finite-time stabilisation of the generalized Bouc-Wen model (Flores & Rakotondrabe, 2023).

The closed loop of the authors' ``completo.slx`` (github.com/gfloresc/L-CSS-Bouc-Wen at
c12f11c), assembled from blocks:

* plant: piezoloop's generalized Bouc-Wen model (``models.generalized_bouc_wen``; its rate
  ``models.generalized_bouc_wen.generalized_bouc_wen_rate`` inside ``_kernels._plant_rates``, with (1b)), with
  the disturbances ``delta_x = -3 - 10 cos(0.2 t + 10)``, ``delta_h = 8 sin t`` (chart
  ``disturbances``) added to x_dot and h_dot;
* law: ``laws.finite_time`` (virtual control h_d and u_dot), with h_d_dot from an
  emulated Simulink Derivative block and the +-40 Saturation1 block, as shipped, or by the
  chain rule (switch ``h_d_dot``);
* observer: ``observers.finite_time``;
* the open loop of the same model (``u = x_r``, ``u_dot = x_r_dot``, the same disturbances),
  which the model simulates beside the closed loop for the supplement's Fig. 2 (right).

State ``z = [x, h, x_hat, h_hat, u, x_ol, h_ol]`` (µm, µm, µm, µm, V, µm, µm); x(0) = 3,
h(0) = -2 (Integrator [57] and [110]), x_hat(0) = h_hat(0) = 0 ([69]), u(0) = 0 ([13]).
Solver as shipped: ode5 at 1e-4 s to 15 s (``configSet0.xml``), here ``solvers.rk_fixed`` on
``solvers.ODE5``.

**The Derivative block.** Simulink's Derivative block outputs ``(v(t) - v(T)) / (t - T)``,
where ``(T, v(T))`` is the newest of two stored major-step inputs with ``T < t``, and 0 until
two major steps are stored; the store happens at every major step, after the outputs
(Simulink Coder's ``TimeStampA/B``, ``LastUAtTimeA/B``). So inside an ode5 step from t_k the
stages see the difference quotient from t_k to the stage time, and the first stage
(c = 0) the quotient over the last step. :func:`derivative_block_output` and
:func:`derivative_block_update` hold the two banks in the solver's ``mem``.
"""

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .. import solvers
from .._kernels import JIT, KIND_GENERALIZED_BOUC_WEN, _plant_rates
from ..laws.finite_time import (SAT_ATAN, SAT_TANH, FiniteTimeGains, finite_time_law,
                                virtual_control)
from ..observers.finite_time import FiniteTimeObserver, finite_time_observer_rate
from . import LetterRun, Row

NAME = "finite-time-2023"
TITLE = "Finite-time stabilization of the generalized Bouc-Wen model for piezoelectric systems"
CITATION = ("G. Flores and M. Rakotondrabe, \"Finite-time stabilization of the generalized "
            "Bouc-Wen model for piezoelectric systems\", IEEE Control Systems Letters 7 (2023) "
            "(README's BibTeX; volume, pages and DOI 10.1109/LCSYS.2022.3187127 not verified), "
            "with its supplementary material and github.com/gfloresc/L-CSS-Bouc-Wen at c12f11c "
            "(completo.slx, params_completo.m).")

SWITCHES = {
    "phi_law": "F1: the law's bound on the betas, 1/V: 0.0086 = sum |beta_i| as shipped "
               "(params_completo.m:57); the supplement's q = 0.0095",
    "phi_observer": "F1: the observer's bound, 1/V: 1.1 sum |beta_i| = 0.00946 as shipped "
                    "(params_completo.m:59); the supplement's 0.0095",
    "saturation": "F3: the virtual control's smooth saturation: 'tanh' as shipped (tops out at "
                  "L + 1/a = 481.8), 'atan' (tops out at M = 500)",
    "h_d_dot": "F4: 'derivative' as shipped (Simulink Derivative block on h_d, evaluated at "
               "every ode5 stage as Simulink does), 'held' (the block's major-step output held "
               "over the stages), 'analytic' (the chain rule along the trajectory, the "
               "algebraic loop through u_dot solved)",
    "h_d_dot_limit": "F4: the Saturation1 block on the Derivative block's output, µm/s: 40 as "
                     "shipped; math.inf removes it (with h_d_dot='derivative' only)",
    "observer_x_sign": "F5: sign of the x_hat correction: +1 as shipped (zhat_dot = g - "
                       "correction_term with correction_term = -k1_o phi1), -1 the damping sign",
    "outer_sign": "the sign of sigma + k_x2 sgn(e_x) in h_d: +1 as shipped (with h = h_d, "
                  "e_x_dot = +sigma + k_x2 sgn(e_x): positive feedback), -1 the damping sign",
    "disturbances": "the Gain [163]/[164] on the disturbances: 1.0 as shipped, 0.0 removes them",
}

H_D_DOT_MODES = {"derivative": 0, "analytic": 1, "held": 2}
SATURATIONS = {"tanh": SAT_TANH, "atan": SAT_ATAN}

# params_completo.m (file:line): tau 3, alpha 6, freq 7, A_h 13, k 16; betas 50-55
TAU = 0.001
X_R_AMPLITUDE = 80.0                   # alpha, µm
X_R_OMEGA = 2.0 * math.pi / 10.0       # freq, rad/s (0.1 Hz)
PLANT = dict(d_p=1.0773, A_bw=0.40648, B_bw=0.0032, G_bw=0.0, beta_2=0.0035, beta_3=-0.0010,
             beta_4=-0.0003, beta_5=-0.0002, beta_6=0.0004, n_bw=1.0, tau=TAU)
Z0 = (3.0, -2.0, 0.0, 0.0, 0.0, 3.0, -2.0)   # Integrators [57], [69], [13], [110]
DT = 1e-4                                     # configSet0.xml: ode5, FixedStep 1e-4
T_END = 15.0                                  # StopTime 15

Z_X, Z_H, Z_X_HAT, Z_H_HAT, Z_U, Z_X_OL, Z_H_OL = 0, 1, 2, 3, 4, 5, 6
N_Z = 7
# _kernels._plant_rates reads the plant's slots from a layout [x, h, end, ...]; the two
# travel in the record (as globals numba would type them as literals and compile the
# plant twice)
LAY = (Z_X, Z_H, Z_H + 1, Z_X_HAT, Z_H_HAT, Z_U, -1)
LAY_OL = (Z_X_OL, Z_H_OL, Z_H_OL + 1, -1, -1, -1, -1)
O_U_DOT, O_H_D, O_H_D_DOT, O_H_D_DOT_RAW, O_X_R, O_DEN, O_E_H = 0, 1, 2, 3, 4, 5, 6
N_OUT = 7
OUTPUT_NAMES = ("u_dot", "h_d", "h_d_dot", "h_d_dot_raw", "x_r", "denominator", "e_h")
# mem, shape (2, N_Z): row 0 holds the Derivative block's banks (T_A, v_A, T_B, v_B) in
# columns 0-3 and its last major-step output in column 4 (for h_d_dot="held"), row 1 is a scratch row for update's plant rates (a C row, as the solver's
# stage rows, so the blocks compile for one array type)
M_BANKS, M_SCRATCH = 0, 1


class FiniteTimeLoop(NamedTuple):
    """The closed loop of ``completo.slx`` as a record of ``solvers``.

    ``pk`` is the plant's kernel pack and ``m`` the controller's (the same model: the law
    and observer read A, B, d_p, A_bw from it), both as tuples; ``lay`` and ``lay_ol`` the
    slots of the closed and the open loop's plant (:data:`LAY`, :data:`LAY_OL`).
    """

    pk: tuple
    m: tuple
    lay: tuple
    lay_ol: tuple
    law: FiniteTimeGains
    observer: FiniteTimeObserver
    h_d_dot_mode: int
    h_d_dot_limit: float
    disturbance_gain: float


@njit(**JIT)
def reference(t):
    """``(x_r, x_r_dot, x_r_ddot)`` of chart ``xr``: ``80 sin(2 pi t / 10)`` µm."""
    s = math.sin(X_R_OMEGA * t)
    c = math.cos(X_R_OMEGA * t)
    return X_R_AMPLITUDE * s, X_R_OMEGA * X_R_AMPLITUDE * c, -X_R_OMEGA ** 2 * X_R_AMPLITUDE * s


@njit(**JIT)
def disturbances(t):
    """``(delta_x, delta_h)`` of chart ``disturbances``, verbatim (µm/s)."""
    return -3.0 - 10.0 * math.cos(0.2 * t + 10.0), 8.0 * math.sin(t)


@njit(**JIT)
def derivative_block_output(bank, t, v):
    """Output of a Simulink Derivative block at time ``t`` for input ``v``.

    ``bank[0:4] = (T_A, v_A, T_B, v_B)``: the two stored major steps, ``inf`` where empty.

    ``(v - v(T)) / (t - T)`` for the newest stored major step ``T < t``; 0 while no stored
    step lies before ``t`` (the block's initial output).
    """
    t_a, v_a, t_b, v_b = bank[0], bank[1], bank[2], bank[3]
    if t_a >= t and t_b >= t:
        return 0.0
    last_t, last_v = t_a, v_a
    if t_a < t_b:
        if t_b < t:
            last_t, last_v = t_b, v_b
    elif t_a >= t:
        last_t, last_v = t_b, v_b
    return (v - last_v) / (t - last_t)


@njit(**JIT)
def derivative_block_update(bank, t, v):
    """Store the major step ``(t, v)`` into the older (or an empty, ``inf``) bank."""
    if bank[0] == math.inf:
        j = 0
    elif bank[2] == math.inf:
        j = 2
    elif bank[0] < bank[2]:
        j = 0
    else:
        j = 2
    bank[j] = t
    bank[j + 1] = v


@njit(**JIT)
def _controller(s, t, z, mem, dz):
    """The law's signals at ``(t, z)``: ``(u_dot, h_d, h_d_dot, raw, x_r, den, e_h)``.

    Writes the plant's rates with ``u_dot = 0`` into ``dz`` on the way (for x_dot, which
    does not depend on u_dot; the caller overwrites them).
    """
    x = z[Z_X]
    u = z[Z_U]
    x_r, x_r_dot, x_r_ddot = reference(t)
    h_d, d_y, d_u, d_xr, d_xr_dot = virtual_control(s.law, s.m, x, u, x_r, x_r_dot)
    if s.h_d_dot_mode != 1:
        # (1) as shipped: Derivative block [32], then Saturation1 [165]; "held": the output
        # of the last major step (bank slot 4, written by update) at every stage
        if s.h_d_dot_mode == 0:
            raw = derivative_block_output(mem[M_BANKS], t, h_d)
        else:
            raw = mem[M_BANKS, 4]
        h_d_dot = min(max(raw, -s.h_d_dot_limit), s.h_d_dot_limit)
        u_dot, e_h, den, _ = finite_time_law(s.law, s.m, z[Z_H_HAT], h_d, h_d_dot)
    else:
        # (1') chain rule: h_d_dot = d_y x_dot + d_u u_dot + (x_r terms) = c + d_u u_dot;
        # the law u_dot den = -k_h sgn(e_h) + c + d_u u_dot, solved for u_dot
        delta_x, delta_h = disturbances(t)
        g = s.disturbance_gain
        _plant_rates(z, u, 0.0, g * delta_x, g * delta_h, KIND_GENERALIZED_BOUC_WEN, s.pk,
                     s.lay, dz)
        c = d_y * dz[Z_X] + d_xr * x_r_dot + d_xr_dot * x_r_ddot
        _, e_h, den, num = finite_time_law(s.law, s.m, z[Z_H_HAT], h_d, c)
        u_dot = num / (den - d_u)
        raw = c + d_u * u_dot
        h_d_dot = raw
    return u_dot, h_d, h_d_dot, raw, x_r, den, e_h


@njit(**JIT)
def _loop_rhs(s, t, z, mem, dz):
    # (1) the controller: h_d, h_d_dot, u_dot
    u_dot, h_d, h_d_dot, raw, x_r, den, e_h = _controller(s, t, z, mem, dz)
    u = z[Z_U]
    delta_x, delta_h = disturbances(t)
    g = s.disturbance_gain
    # (2) the plant (G1) + (1b), disturbed
    _plant_rates(z, u, u_dot, g * delta_x, g * delta_h, KIND_GENERALIZED_BOUC_WEN, s.pk,
                 s.lay, dz)
    # (3) the observer, on the measured x
    dz[Z_X_HAT], dz[Z_H_HAT] = finite_time_observer_rate(s.observer, s.m, z[Z_X_HAT],
                                                         z[Z_H_HAT], z[Z_X], u, u_dot)
    # (4) u = integral of u_dot (Integrator [13])
    dz[Z_U] = u_dot
    # (5) the open loop: u = x_r, u_dot = x_r_dot
    x_r, x_r_dot, _ = reference(t)
    _plant_rates(z, x_r, x_r_dot, g * delta_x, g * delta_h, KIND_GENERALIZED_BOUC_WEN, s.pk,
                 s.lay_ol, dz)


@njit(**JIT)
def _loop_update(s, t, z, mem, out):
    # the outputs of the major step, then the Derivative block stores its input
    u_dot, h_d, h_d_dot, raw, x_r, den, e_h = _controller(s, t, z, mem, mem[M_SCRATCH])
    out[O_U_DOT] = u_dot
    out[O_H_D] = h_d
    out[O_H_D_DOT] = h_d_dot
    out[O_H_D_DOT_RAW] = raw
    out[O_X_R] = x_r
    out[O_DEN] = den
    out[O_E_H] = e_h
    mem[M_BANKS, 4] = derivative_block_output(mem[M_BANKS], t, h_d)   # for "held"
    derivative_block_update(mem[M_BANKS], t, h_d)


solvers.register(FiniteTimeLoop, _loop_rhs, _loop_update)


@njit(cache=True, nogil=True)
def simulate_loop(s, z0, dt, n_steps, every, mem, a, b, c):
    """``solvers.rk_fixed`` on the loop ``s`` (the cached wrapper: see ``solvers``)."""
    return solvers.rk_fixed(s, z0, 0.0, dt, n_steps, every, mem, N_OUT, a, b, c)


def make_loop(*, phi_law=None, phi_observer=None, saturation="tanh", h_d_dot="derivative",
              h_d_dot_limit=40.0, observer_x_sign=1.0, outer_sign=1.0, disturbances=1.0):
    """The :class:`FiniteTimeLoop` record for the switches (defaults: as shipped)."""
    from ..models.generalized_bouc_wen import GeneralizedBoucWen
    from ..params import PiezoloopError

    if saturation not in SATURATIONS:
        raise PiezoloopError(f"saturation must be one of {', '.join(SATURATIONS)}, "
                             f"got {saturation!r}")
    if h_d_dot not in H_D_DOT_MODES:
        raise PiezoloopError(f"h_d_dot must be one of {', '.join(H_D_DOT_MODES)}, "
                             f"got {h_d_dot!r}")
    if observer_x_sign not in (1.0, -1.0):
        raise PiezoloopError(f"observer_x_sign must be +1 or -1, got {observer_x_sign!r}")
    if outer_sign not in (1.0, -1.0):
        raise PiezoloopError(f"outer_sign must be +1 or -1, got {outer_sign!r}")
    if not h_d_dot_limit > 0.0:
        raise PiezoloopError(f"h_d_dot_limit must be > 0, got {h_d_dot_limit!r}")
    law = FiniteTimeGains(saturation=SATURATIONS[saturation], outer_sign=float(outer_sign))
    if phi_law is not None:
        law = law._replace(phi=float(phi_law))
    obs = FiniteTimeObserver(s_x=float(observer_x_sign))
    if phi_observer is not None:
        obs = obs._replace(phi_hat=float(phi_observer))
    pk = tuple(float(v) for v in GeneralizedBoucWen(**PLANT).kernel_pack())
    return FiniteTimeLoop(pk=pk, m=pk, lay=LAY, lay_ol=LAY_OL, law=law, observer=obs,
                          h_d_dot_mode=H_D_DOT_MODES[h_d_dot],
                          h_d_dot_limit=float(h_d_dot_limit),
                          disturbance_gain=float(disturbances))


def simulate(loop, t_end=T_END, dt=DT, every=1, z0=Z0):
    """Run ``loop`` with ode5 at ``dt`` to ``t_end``; returns ``(t, Z, Y, status)``."""
    a, b, c = solvers.ODE5
    n = int(round(t_end / dt))
    mem = np.zeros((2, N_Z))
    mem[M_BANKS, 0] = mem[M_BANKS, 2] = math.inf
    return simulate_loop(loop, np.array(z0, dtype=float), dt, n, every, mem, a, b, c)


H_HAT_ZERO_DEN = PLANT["A_bw"] / FiniteTimeGains().phi
"""``abs(h_hat)`` (µm) where the law's denominator ``A_bw - Phi abs(h_hat)`` is 0: 47.27 µm."""

T_OBSERVER = 0.05      # the supplement's Fig. 1 zoom: the observer errors after 0.05 s
T_TRACKING = 1.0       # tracking error counted after the first second (the h_d transient)
STABLE_BAND = 10.0     # µm: "stable" until |x - x_r| first leaves this band after T_TRACKING


def metrics(T, Z, Y, status):
    """The compared numbers of one run (units in the keys), NaN-safe after a divergence."""
    with np.errstate(over="ignore", invalid="ignore"):
        return _metrics(T, Z, Y, status)


def _metrics(T, Z, Y, status):
    x, h, x_hat, h_hat, u, x_ol, h_ol = Z.T
    ok = np.isfinite(Z).all(axis=1)
    obs = ok & (T > T_OBSERVER)
    trk = ok & (T > T_TRACKING)
    e_1 = x_hat - x
    u_abs = np.where(ok, np.abs(u), -np.inf)
    lost = (T > T_TRACKING) & ~(np.abs(x - Y[:, O_X_R]) <= STABLE_BAND)   # NaN counts as lost
    return {
        "status": int(status),
        "t_reached_s": float(T[ok][-1]),
        "t_stable_s": float(T[np.argmax(lost)]) if lost.any() else float(T[-1]),
        "max_abs_u_V": float(u_abs.max()),
        "t_max_abs_u_s": float(T[int(np.argmax(u_abs))]),
        "max_abs_observer_error_x_um": float(np.abs(e_1[obs]).max()),
        "max_abs_observer_error_h_um": float(np.abs(h_hat - h)[obs].max()),
        "rms_observer_error_x_um": float(np.sqrt(np.mean(e_1[trk] ** 2))),
        "max_abs_error_um": float(np.abs(x - Y[:, O_X_R])[trk].max()),
        "rms_error_um": float(np.sqrt(np.mean((x - Y[:, O_X_R])[trk] ** 2))),
        "max_abs_h_hat_um": float(np.abs(h_hat[ok]).max()),
        "min_denominator_um_per_V": float(np.nanmin(Y[ok, O_DEN])),
        "max_abs_open_loop_error_um": float(np.abs(x_ol - Y[:, O_X_R])[ok].max()),
        "clipped_fraction": float(np.mean(np.abs(Y[ok, O_H_D_DOT_RAW])
                                          > np.abs(Y[ok, O_H_D_DOT]))),
    }


# (quantity, unit, published or None, the metric); the published figures are the issue's
# reading of the supplement's Figs. 1-2: stable over 15 s, |u| <= 80 V, observer errors
# within 4 µm after 0.05 s
_ROWS = (
    ("tracking within 10 µm until", "s", 15.0, "t_stable_s"),
    ("max abs(u)", "V", 80.0, "max_abs_u_V"),
    ("max abs(x_hat - x) after 0.05 s", "µm", 4.0, "max_abs_observer_error_x_um"),
    ("max abs(h_hat - h) after 0.05 s", "µm", 4.0, "max_abs_observer_error_h_um"),
    ("max abs(x - x_r) after 1 s", "µm", None, "max_abs_error_um"),
    ("rms(x_hat - x) after 1 s", "µm", None, "rms_observer_error_x_um"),
    ("rms(x - x_r) after 1 s", "µm", None, "rms_error_um"),
    ("max abs(h_hat)", "µm", None, "max_abs_h_hat_um"),
    ("min of A_bw - Phi abs(h_hat)", "µm/V", None, "min_denominator_um_per_V"),
    ("share of major steps with h_d_dot clipped", "1", None, "clipped_fraction"),
)

# one switch moved from the run's own settings per case (the sweep of the F1-F5)
_CASES = (
    ("F1 law's bound 0.0095", dict(phi_law=0.0095)),
    ("F1 observer's bound 0.0095", dict(phi_observer=0.0095)),
    ("F1 both bounds 0.0095", dict(phi_law=0.0095, phi_observer=0.0095)),
    ("F3 atan saturation", dict(saturation="atan")),
    ("F4 analytic h_d_dot", dict(h_d_dot="analytic")),
    ("F4 Derivative held over the stages", dict(h_d_dot="held")),
    ("F4 no +-40 limit", dict(h_d_dot_limit=math.inf)),
    ("F5 x_hat sign -1", dict(observer_x_sign=-1.0)),
    ("outer sign -1", dict(outer_sign=-1.0)),
    ("outer sign -1, analytic h_d_dot", dict(outer_sign=-1.0, h_d_dot="analytic")),
    ("no disturbances", dict(disturbances=0.0)),
)
_QUICK_CASES = ("F5 x_hat sign -1",)


def _case_name(switches):
    return "as shipped" if not switches else ", ".join(f"{k}={v}" for k, v in switches.items())


def _rows(case, m, main):
    rows = []
    for quantity, unit, published, key in _ROWS:
        note = ""
        if main and key == "max_abs_u_V":
            note = f"at t = {m['t_max_abs_u_s']:.3f} s"
        if key == "t_stable_s" and m[key] < T_TRACKING + 0.01:
            note = "already outside the band at 1 s"
        if key == "min_denominator_um_per_V":
            note = "crossed zero" if m[key] < 0 else "stays > 0"
        if not main:
            published = None
        rows.append(Row(NAME, case, quantity, unit, published, m[key], note))
    return rows


def run(*, quick=False, **switches):
    """Reproduce the letter: the shipped loop (or ``switches``), then one case per switch.

    ``quick`` runs the main case and the F5 case only, each over the full 15 s (the runs
    are short once compiled; the cases cost little next to the compilation). Rows carry the
    published figure only for the main case; the other cases are the switch study
    (docs/letters.md, the finite-time letter).
    """
    from ..params import PiezoloopError

    unknown = sorted(set(switches) - set(SWITCHES))
    if unknown:
        raise PiezoloopError(f"unknown switch {unknown[0]!r} of {NAME}; "
                             f"choose from {', '.join(SWITCHES)}")
    main_name = _case_name(switches)
    T, Z, Y, status = simulate(make_loop(**switches))
    main = metrics(T, Z, Y, status)
    rows = _rows(main_name, main, True)
    rows.append(Row(NAME, main_name, "max abs(x_ol - x_r), open loop u = x_r", "µm", None,
                    main["max_abs_open_loop_error_um"], "the supplement's Fig. 2 (right)"))
    runs = {}
    for case, sw in _CASES:
        if quick and case not in _QUICK_CASES:
            continue
        Tc, Zc, Yc, sc = simulate(make_loop(**dict(switches, **sw)))
        runs[case] = (Tc, Zc, Yc)
        rows += _rows(case, metrics(Tc, Zc, Yc, sc), False)
    figures = [
        (f"{NAME}_fig1_observer_and_states.png", lambda: _fig1(T, Z, Y)),
        (f"{NAME}_fig2_control_and_maps.png", lambda: _fig2(T, Z, Y)),
    ]
    if runs:
        figures.append((f"{NAME}_switches.png", lambda: _fig_switches(T, Z, Y, runs)))
    return LetterRun(NAME, TITLE, CITATION, rows, figures)


_STRIDE = 10    # the figures draw every 10th step (1e-3 s)


def _fig1(T, Z, Y):
    """The supplement's Fig. 1: observer (zoom 0-0.05 s) and (x, h) against (x_r, h_d)."""
    from ..plots import plt

    fig, ax = plt.subplots(2, 2, figsize=(10, 6), sharex="col")
    T0, Z0, z = T, Z, T <= 0.05      # the zoom at full resolution, the rest every 10th step
    T, Z, Y = T[::_STRIDE], Z[::_STRIDE], Y[::_STRIDE]
    ax[0, 0].plot(T0[z], Z0[z, Z_X], label="x")
    ax[0, 0].plot(T0[z], Z0[z, Z_X_HAT], "--", label="x_hat")
    ax[1, 0].plot(T0[z], Z0[z, Z_H], label="h")
    ax[1, 0].plot(T0[z], Z0[z, Z_H_HAT], "--", label="h_hat")
    ax[0, 1].plot(T, Y[:, O_X_R], label="x_r")
    ax[0, 1].plot(T, Z[:, Z_X], "--", label="x")
    ax[1, 1].plot(T, Y[:, O_H_D], label="h_d")
    ax[1, 1].plot(T, Z[:, Z_H], "--", label="h")
    for a, lab in zip(ax.flat, ("µm", "µm", "µm", "µm")):
        a.set_ylabel(lab)
        a.legend(loc="best", fontsize=8)
    ax[1, 0].set_xlabel("t (s)")
    ax[1, 1].set_xlabel("t (s)")
    fig.suptitle(f"{NAME}: observer (left, 0-0.05 s) and states against references (right)")
    fig.tight_layout()
    return fig


def _fig2(T, Z, Y):
    """The supplement's Fig. 2: u, and the open- and closed-loop maps x against x_r."""
    from ..plots import plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    T, Z, Y = T[::_STRIDE], Z[::_STRIDE], Y[::_STRIDE]
    ax[0].plot(T, Z[:, Z_U])
    ax[0].axhline(80.0, color="k", lw=0.5, ls=":")
    ax[0].axhline(-80.0, color="k", lw=0.5, ls=":")
    ax[0].set_xlabel("t (s)")
    ax[0].set_ylabel("u (V)")
    ax[1].plot(Y[:, O_X_R], Z[:, Z_X_OL], label="open loop, u = x_r")
    ax[1].plot(Y[:, O_X_R], Z[:, Z_X], label="closed loop")
    ax[1].set_xlabel("x_r (µm)")
    ax[1].set_ylabel("x (µm)")
    ax[1].legend(loc="best", fontsize=8)
    fig.suptitle(f"{NAME}: the command and the input-output maps, disturbed")
    fig.tight_layout()
    return fig


def _fig_switches(T, Z, Y, runs):
    """Tracking error and the law's denominator, as shipped and under each switch."""
    from ..plots import plt

    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    T, Z, Y = T[::_STRIDE], Z[::_STRIDE], Y[::_STRIDE]
    runs = {c: tuple(v[::_STRIDE] for v in r) for c, r in runs.items()}
    ax[0].semilogy(T, np.abs(Z[:, Z_X] - Y[:, O_X_R]) + 1e-6, lw=0.6, label="as shipped")
    ax[1].plot(T, Y[:, O_DEN], lw=0.6, label="as shipped")
    for case, (Tc, Zc, Yc) in runs.items():
        ax[0].semilogy(Tc, np.abs(Zc[:, Z_X] - Yc[:, O_X_R]) + 1e-6, lw=0.6, label=case)
        ax[1].plot(Tc, Yc[:, O_DEN], lw=0.6, label=case)
    ax[1].axhline(0.0, color="k", lw=0.5)
    ax[1].set_ylim(-0.5, 0.5)
    ax[0].set_ylabel("|x - x_r| (µm)")
    ax[1].set_ylabel("A_bw - Phi |h_hat| (µm/V)")
    ax[1].set_xlabel("t (s)")
    ax[0].legend(loc="best", fontsize=7)
    fig.tight_layout()
    return fig


# Last step of the import: drop this module's cached kernels if its sources changed.
from .. import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
