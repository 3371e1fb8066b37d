"""The NMPC letter (Flores, Aldana and Rakotondrabe 2022), reproduced from ``PiezoMPC2_17.slx``.

The closed loop as shipped (github.com/gfloresc/MPC_Gen_Bouc-Wen, commit bf4de4c3cf53)::

    plant      x_dot = A x + B (d_p u - h) + g_d delta_x,  h_dot = f(h, u, u_dot) + g_d delta_h
               (models.GeneralizedBoucWen through _kernels._plant_rates; g_d = 0 as shipped)
    u          u_dot = v_k held over [t_k, t_k + T_s) (the MPC's MV, zero-order hold): u ramps
    observer   (6), observers.sign_injection, fed the true x; as shipped it only feeds plots
    h_d        (15) from the true x, x_d = 80 sin(omega t), x_d_dot = 80 cos(omega t)
               (the coded derivative lacks omega), laws.nmpc.virtual_control
    NMPC       every T_s = 5 ms on the true h: laws.nmpc.solve

The continuous part is one record, :class:`MPCLoop`, registered with
:mod:`piezoloop.solvers` and integrated by ``rk_fixed`` on ``ode5`` at 1e-4 s (the model's
solver, ``configSet0.xml``) from sample to sample; the NMPC runs in Python between the
calls (scipy's optimiser), with the held ``v`` in ``mem[0]``. The open-loop run (Fig. 6a)
is the same record with ``u = x_d``, ``u_dot`` = the coded ``x_d_dot`` (block ``Open loop
system``).

Sources: ``piezo_main.m`` (lines cited in :data:`PARAMETERS`), the charts ``plant``,
``observer``, ``hd``, ``xd``, ``disturbances`` and Integrator [10] (``[3 -2]``) of
``PiezoMPC2_17.slx``; ``docs/letters-models.md`` section 1 has the verbatim code.
"""

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .. import _kernels as K
from .. import solvers
from ..laws import nmpc as L
from ..models.generalized_bouc_wen import GeneralizedBoucWen
from ..observers import sign_injection as O
from ..params import PiezoloopError
from . import LetterRun, Row

NAME = "mpc-2022"
TITLE = ("Model predictive control based on the generalized Bouc-Wen model for "
         "piezoelectric actuators in robotic hand with only position measurements")
CITATION = ("G. Flores, N. Aldana and M. Rakotondrabe, IEEE Control Systems Letters 6, "
            "2186-2191, 2022, doi:10.1109/LCSYS.2021.3136456; model github.com/gfloresc/"
            "MPC_Gen_Bouc-Wen, commit bf4de4c3cf53 (PiezoMPC2_17.slx, piezo_main.m)")

SWITCHES = {
    "parameter_set": "Table I set (1, 2 or 3): 1 = (d_p 1.0773, A_bw 0.40648), the letter's "
                     "Figs. 3-6 and 8; piezo_main.m's active line 55-56 is set 2 (0.9, 1.6)",
    "observer_in_loop": "M1: False as shipped (the NMPC gets the true h, (15) the true x); "
                        "True as printed (Fig. 2: h_hat to the NMPC, x_hat to (15))",
    "disturbance_gain": "M2: 0 as shipped (Gain [134] = 0); 1 as printed (delta_x = 30 µm, "
                        "delta_h = 25 sin t µm/s)",
    "xd_dot_exact": "M3: False as shipped (xd_dot = 80 cos(omega t), omega missing); True: "
                    "the true derivative",
    "prediction": "M5: 'trapezoid' as shipped (nlmpc's discretisation of a continuous-time "
                  "model); 'euler' as printed (forward Euler, Sec. IV.B.1)",
    "cost": "M6: 'as_coded' (CostFunctionSimulink.m: 1e-4 u_dot^2 over the p = 10 rows); "
            "'as_printed' ((17): over the m = 2 moves)",
    "output_weight": "M6: 'squared' as shipped (the toolbox's standard cost, (w_y e)^2 = "
                     "4 e^2); 'as_R' ((17) with R = diag(2): 2 e^2)",
    "u_in_prediction": "M7: 'held' as shipped (u a parameter of StateFunction.m); "
                       "'integrated' (u_{i+1} = u_i + T_s u_dot_i)",
}
DEFAULTS = {"parameter_set": 1, "observer_in_loop": False, "disturbance_gain": 0.0,
            "xd_dot_exact": False, "prediction": "trapezoid", "cost": "as_coded",
            "output_weight": "squared", "u_in_prediction": "held"}

PARAMETER_SETS = {1: (1.0773, 0.40648), 2: (1.6, 0.9), 3: (10.0, 0.4297)}
"""``{set: (d_p µm/V, A_bw µm/V)}``: ``piezo_main.m`` lines 55-56, ``Abw = 0.9; % 0.40648 ,
0.9 , 0.4297`` and ``dp = 1.6; % 1.0773 , 1.6 , 10`` (Table I of the letter is an image)."""

PARAMETERS = {
    "betas": "lines 41-46: 0.0032, 0.0035, -0.0010, -0.0003, -0.0002, 0.0004 (1/V)",
    "tau": "line 48: 0.001 s (A = -1/tau, B = 1/tau, lines 49-50)",
    "kappa": "line 59: 500 1/s", "alpha": "line 60: 80 µm", "freq": "line 61: 2 pi/10 rad/s",
    "theta": "line 65: 100 1/s", "K": "lines 73-74: 10 I",
    "Ts, p, m": "lines 13-18: 0.005 s, 10, 2", "weights": "line 22: OutputVariables 2.0; "
    "CostFunctionSimulink.m: a = 0.0001",
    "initial": "Integrator [10]: z(0) = [3 -2] (x, h); u(0) = 0; observer [0; 0]",
    "solver": "configSet0.xml: ode5, FixedStep 1e-4, StopTime 40",
}

ALPHA, OMEGA, KAPPA = 80.0, 2.0 * math.pi / 10.0, 500.0
DELTA_X, DELTA_H = 30.0, 25.0          # µm/s on x_dot and h_dot, delta_h = 25 sin t
X0, H0 = 3.0, -2.0
DT, T_END, T_QUICK = 1e-4, 40.0, 3.0
T_SETTLED = 2.0                        # the metrics' window t >= 2 s (the issue's)

# state z and recorded outputs
Z_X, Z_H, Z_U, Z_X_HAT, Z_H_HAT = range(5)
O_X_D, O_H_D, O_E, O_EPS_1, O_EPS_2, O_U_DOT = range(6)
N_OUT = 6


class MPCLoop(NamedTuple):
    """The continuous part of the loop: plant, observer, reference, disturbances.

    ``pk`` is the plant's ``kernel_pack()``; ``lay``/``lay_obs`` the int64 slots of
    ``(x, h)`` and ``(x_hat, h_hat)`` in ``z`` (``_kernels.L_X``, ``L_M0``); ``lm``/``lg``
    the model and gains of (15) (``laws.nmpc.law_model``, ``coded_gains``).
    """

    pk: np.ndarray
    lay: np.ndarray
    lay_obs: np.ndarray
    kind: int
    lm: K.LawModel
    lg: K.LawGains
    obs: O.SignInjectionObserver
    alpha: float
    omega: float
    xd_dot_factor: float          # 1 as coded (omega missing), omega when exact
    disturbance_gain: float
    observer_in_loop: bool
    open_loop: bool


@njit(**K.INLINE)
def reference(s, t):
    """``(x_d, x_d_dot)`` of chart ``xd``: ``alpha sin(omega t)``, ``alpha cos(omega t)`` times
    ``xd_dot_factor`` (1 as coded)."""
    return s.alpha * math.sin(s.omega * t), s.alpha * s.xd_dot_factor * math.cos(s.omega * t)


@njit(**K.INLINE)
def _inputs(s, t, z, mem):
    if s.open_loop:                # block "Open loop system": u = xd, udot = xd_dot
        return reference(s, t)
    return z[Z_U], mem[0]


@njit(**K.ASSEMBLER)
def _rhs(s, t, z, mem, dz):
    u, u_dot = _inputs(s, t, z, mem)
    g = s.disturbance_gain
    K._plant_rates(z, u, u_dot, g * DELTA_X, g * DELTA_H * math.sin(t), s.kind, s.pk, s.lay, dz)
    dz[Z_U] = u_dot
    O.rate(s.obs, z, z[Z_X], u, u_dot, s.kind, s.pk, s.lay_obs, dz)


@njit(**K.ASSEMBLER)
def _update(s, t, z, mem, out):
    u, u_dot = _inputs(s, t, z, mem)
    x_d, x_d_dot = reference(s, t)
    y = z[Z_X_HAT] if s.observer_in_loop else z[Z_X]
    out[O_X_D] = x_d
    out[O_H_D] = L.virtual_control(y, u, x_d, x_d_dot, s.lm, s.lg)
    out[O_E] = z[Z_X] - x_d
    out[O_EPS_1] = z[Z_X_HAT] - z[Z_X]
    out[O_EPS_2] = z[Z_H_HAT] - z[Z_H]
    out[O_U_DOT] = u_dot


solvers.register(MPCLoop, _rhs, _update)


@njit(**K.JIT)
def advance(s, z0, t0, dt, n_steps, every, mem, a, b, c):
    """``solvers.rk_fixed`` on :class:`MPCLoop` (the cached wrapper: driver and equations)."""
    return solvers.rk_fixed(s, z0, t0, dt, n_steps, every, mem, N_OUT, a, b, c)


def check_switches(switches):
    """The switches with defaults filled in; PiezoloopError on an unknown name or value."""
    unknown = sorted(set(switches) - set(SWITCHES))
    if unknown:
        raise PiezoloopError(f"{NAME}: unknown switch {unknown[0]!r}; choose from "
                             f"{', '.join(SWITCHES)}")
    sw = dict(DEFAULTS, **switches)
    choices = {"parameter_set": (1, 2, 3), "prediction": ("trapezoid", "euler"),
               "cost": ("as_coded", "as_printed"), "output_weight": ("squared", "as_R"),
               "u_in_prediction": ("held", "integrated"),
               "observer_in_loop": (False, True), "xd_dot_exact": (False, True)}
    for k, ok in choices.items():
        if sw[k] not in ok:
            raise PiezoloopError(f"{NAME}: {k} = {sw[k]!r}; choose from {ok}")
    g = sw["disturbance_gain"]
    if not (isinstance(g, (int, float)) and math.isfinite(g)):
        raise PiezoloopError(f"{NAME}: disturbance_gain must be a finite number, got {g!r}")
    return sw


def plant(parameter_set=1):
    """The letter's plant for Table I set ``parameter_set`` (:data:`PARAMETER_SETS`)."""
    d_p, A_bw = PARAMETER_SETS[parameter_set]
    return GeneralizedBoucWen.published(d_p=d_p, A_bw=A_bw, tau=1e-3)


def loop(sw, *, kappa=KAPPA, open_loop=False):
    """The :class:`MPCLoop` and :class:`~piezoloop.laws.nmpc.NMPC` of the switches ``sw``."""
    model = plant(sw["parameter_set"])
    s = MPCLoop(pk=model.kernel_pack(), lay=np.array([0, 1, 2, 3, 4, 2, -1], dtype=np.int64),
                lay_obs=np.array([3, 4, 5, 3, 4, 2, -1], dtype=np.int64),
                kind=K.KIND_GENERALIZED_BOUC_WEN, lm=L.law_model(model),
                lg=L.coded_gains(kappa), obs=O.SignInjectionObserver(100.0, 10.0, 1.0 / model.tau),
                alpha=ALPHA, omega=OMEGA, xd_dot_factor=OMEGA if sw["xd_dot_exact"] else 1.0,
                disturbance_gain=float(sw["disturbance_gain"]),
                observer_in_loop=bool(sw["observer_in_loop"]), open_loop=open_loop)
    law = L.NMPC(w_y_squared=sw["output_weight"] == "squared",
                 mv_over_moves=sw["cost"] == "as_printed",
                 trapezoid=sw["prediction"] == "trapezoid",
                 u_integrated=sw["u_in_prediction"] == "integrated")
    return s, law


class Trajectory(NamedTuple):
    """A recorded run: time (s), states ``z`` (Z_* columns), outputs (O_* columns), the
    NMPC's cost at each sample and the status of the driver."""

    t: np.ndarray
    z: np.ndarray
    out: np.ndarray
    cost: np.ndarray
    status: int


def simulate(s, law, t_end, *, every=10):
    """Run the loop ``s`` with the NMPC ``law`` to ``t_end`` (s); record every ``every`` steps.

    Per sample: the NMPC reads h (true or estimated) and h_d (15) at ``t_k``, solves, and
    ``advance`` integrates ``T_s / DT`` ode5 steps with the first move held.
    """
    n_sub = int(round(law.T_s / DT))
    n_samples = int(round(t_end / law.T_s))
    z = np.array([X0, H0, 0.0, 0.0, 0.0])
    mem = np.zeros(1)
    a, b, c = solvers.ODE5
    ts, zs, outs, costs = [], [], [], []
    guess = np.zeros(2)
    status = solvers.STATUS_OK
    for k in range(n_samples):
        t_k = k * law.T_s
        if not s.open_loop:
            x_d, x_d_dot = reference(s, t_k)
            y, h = (z[Z_X_HAT], z[Z_H_HAT]) if s.observer_in_loop else (z[Z_X], z[Z_H])
            h_d = L.virtual_control(y, z[Z_U], x_d, x_d_dot, s.lm, s.lg)
            v, J = L.solve(law, h, z[Z_U], h_d, s.pk, guess)
            mem[0] = v[0]
            guess = np.array([v[1], v[1]])
            costs.append(J)
        T, Z, Y, status = advance(s, z, t_k, DT, n_sub, every, mem, a, b, c)
        first = 0 if k == 0 else 1
        ts.append(T[first:])
        zs.append(Z[first:])
        outs.append(Y[first:])
        z = Z[-1].copy()
        if status != solvers.STATUS_OK:
            break
    return Trajectory(np.concatenate(ts), np.concatenate(zs), np.concatenate(outs),
                      np.asarray(costs), int(status))


def metrics(tr, t_from=T_SETTLED):
    """The compared numbers of one closed-loop run (units in the keys)."""
    w = tr.t >= t_from - 1e-12
    e = tr.out[w, O_E]
    return {"max_abs_error_um": float(np.max(np.abs(e))),
            "rms_error_um": float(np.sqrt(np.mean(e ** 2))),
            "max_abs_u_V": float(np.max(np.abs(tr.z[w, Z_U]))),
            "max_abs_udot_V_per_s": float(np.max(np.abs(tr.out[w, O_U_DOT]))),
            "max_abs_h_um": float(np.max(np.abs(tr.z[w, Z_H]))),
            "max_abs_h_minus_h_d_um": float(np.max(np.abs(tr.z[w, Z_H] - tr.out[w, O_H_D]))),
            "max_abs_eps_1_um": float(np.max(np.abs(tr.out[w, O_EPS_1]))),
            "max_abs_eps_2_um": float(np.max(np.abs(tr.out[w, O_EPS_2])))}


def hysteresis_amplitude(tr, period=10.0):
    """Open loop (Fig. 6a): ``(h_m, h_M)`` = the widest vertical gap between the rising and
    falling branches of the (u, y) loop over the last period, and the largest ``|y|`` (µm)."""
    w = tr.t >= tr.t[-1] - period - 1e-9
    u = tr.out[w, O_X_D]                      # u = x_d in the open loop
    y = tr.z[w, Z_X]
    du = np.gradient(u)
    grid = np.linspace(0.95 * u.min(), 0.95 * u.max(), 401)
    branches = []
    for sel in (du > 0, du < 0):
        order = np.argsort(u[sel])
        branches.append(np.interp(grid, u[sel][order], y[sel][order]))
    return float(np.max(np.abs(branches[0] - branches[1]))), float(np.max(np.abs(y)))


def _figures(nominal, open_tr, quick):
    from ..plots import plt

    def fig_h():
        fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        ax[0].plot(nominal.t, nominal.z[:, Z_H], label="h")
        ax[0].plot(nominal.t, nominal.out[:, O_H_D], "--", label="h_d (15)")
        ax[0].set_ylabel("µm")
        ax[0].legend()
        ax[0].set_title("mpc-2022, set 1 as shipped: h and h_d (the letter's Fig. 4)")
        ax[1].plot(nominal.t, nominal.out[:, O_E])
        ax[1].set_ylabel("x - x_d (µm)")
        ax[1].set_xlabel("t (s)")
        return fig

    def fig_u():
        fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        ax[0].plot(nominal.t, nominal.z[:, Z_U])
        ax[0].set_ylabel("u (V)")
        ax[0].set_title("mpc-2022, set 1 as shipped: u and u_dot (the letter's Fig. 5)")
        ax[1].plot(nominal.t, nominal.out[:, O_U_DOT])
        ax[1].set_ylabel("u_dot (V/s)")
        ax[1].set_xlabel("t (s)")
        return fig

    def fig_maps():
        fig, ax = plt.subplots(1, 2, figsize=(9, 4))
        ax[0].plot(open_tr.out[:, O_X_D], open_tr.z[:, Z_X])
        ax[0].set_xlabel("u (V)")
        ax[0].set_ylabel("y (µm)")
        ax[0].set_title("open loop (Fig. 6a)")
        ax[1].plot(nominal.out[:, O_X_D], nominal.z[:, Z_X])
        ax[1].set_xlabel("y_d (µm)")
        ax[1].set_title("closed loop (Fig. 6b)")
        return fig

    return [(f"{NAME}-h.png", fig_h), (f"{NAME}-u.png", fig_u), (f"{NAME}-maps.png", fig_maps)]


def run(*, quick=False, **switches):
    """Reproduce the letter: rows of compared numbers and the figures (no files written).

    ``quick`` runs 3 s of the closed loop; the full run 40 s of the closed loop as switched,
    with the output weight unsquared, for the other two sets and with the disturbances.
    Both run four periods (40 s) of the open loop and compare the last (the loop from
    z(0) = [3, -2] settles onto its periodic orbit in the third: 0.887, 0.879, 0.879).
    """
    sw = check_switches(switches)
    t_end = T_QUICK if quick else T_END
    rows = []

    def add(case, quantity, unit, published, value, note=""):
        rows.append(Row(NAME, case, quantity, unit, published, float(value), note))

    s, law = loop(sw)
    nominal = simulate(s, law, t_end)
    m = metrics(nominal)
    case = f"set {sw['parameter_set']}, " + ("disturbed" if sw["disturbance_gain"] else "nominal")
    add(case, "max abs(h), t >= 2 s", "µm", 45.0, m["max_abs_h_um"], "Fig. 4: h within ±45 µm")
    add(case, "max abs(u), t >= 2 s", "V", 110.0, m["max_abs_u_V"], "Fig. 5: u within ±110 V")
    add(case, "max abs(u_dot), t >= 2 s", "V/s", 100.0, m["max_abs_udot_V_per_s"],
        "Fig. 5: u_dot within ±100 V/s")
    add(case, "max abs(u_dot), t >= 0", "V/s", None,
        metrics(nominal, 0.0)["max_abs_udot_V_per_s"],
        "the first moves, from h(0) = -2 µm to h_d(0) = -4.58 µm")
    add(case, "max abs(x - x_d), t >= 2 s", "µm", None, m["max_abs_error_um"],
        "the issue's re-run: 1.1 µm, with the output weight unsquared (see output_weight)")
    add(case, "RMS x - x_d, t >= 2 s", "µm", None, m["rms_error_um"],
        "the issue's re-run: 0.77 µm, with the output weight unsquared")
    add(case, "max abs(h - h_d), t >= 2 s", "µm", None, m["max_abs_h_minus_h_d_um"], "Fig. 4")
    add(case, "max abs(x_hat - x), t >= 2 s", "µm", None, m["max_abs_eps_1_um"], "Fig. 3")
    add(case, "max abs(h_hat - h), t >= 2 s", "µm", None, m["max_abs_eps_2_um"], "Fig. 3")

    open_s, _ = loop(sw, open_loop=True)
    open_tr = simulate(open_s, law, 40.0)      # the fourth period: periodic by the third
    h_m, h_M = hysteresis_amplitude(open_tr)
    add("open loop", "h_m / h_M", "1", 49.0 / 81.0, h_m / h_M,
        "Fig. 6a: h_amp = h_m/h_M ~ 49/81 = 62 %")
    add("open loop", "h_m (widest branch gap)", "µm", 49.0, h_m, "Fig. 6a")
    add("open loop", "h_M (largest abs(y))", "µm", 81.0, h_M, "Fig. 6a")

    if not quick:
        if sw["output_weight"] == "squared":
            tr = simulate(*loop(dict(sw, output_weight="as_R")), t_end)
            mr = metrics(tr)
            case_r = case + ", output_weight=as_R"
            add(case_r, "max abs(x - x_d), t >= 2 s", "µm", None, mr["max_abs_error_um"],
                "the issue's re-run (1.1 µm) is this weighting: 2 e^2, not (2 e)^2")
            add(case_r, "RMS x - x_d, t >= 2 s", "µm", None, mr["rms_error_um"],
                "the issue's re-run: 0.77 µm")
            add(case_r, "max abs(u), t >= 2 s", "V", 110.0, mr["max_abs_u_V"],
                "the issue's re-run: 113.8 V")
        for other in (2, 3):
            if other == sw["parameter_set"]:
                continue
            tr = simulate(*loop(dict(sw, parameter_set=other)), t_end)
            mo = metrics(tr)
            note = "Fig. 7: good tracking for every set"
            if mo["max_abs_error_um"] > 100.0:
                note += ("; lost in the first 0.1 s: the NMPC expects dh/du, the loop moves "
                         "by (d_p - dh/du)/2 per volt, 11 times more for set 3")
            add(f"set {other}, nominal", "max abs(x - x_d), t >= 2 s", "µm", None,
                mo["max_abs_error_um"], note)
            add(f"set {other}, nominal", "max abs(u), t >= 2 s", "V", None, mo["max_abs_u_V"],
                "Fig. 7")
        if not sw["disturbance_gain"]:
            for ps in dict.fromkeys((sw["parameter_set"], 2)):
                tr = simulate(*loop(dict(sw, parameter_set=ps, disturbance_gain=1.0)), t_end)
                md = metrics(tr)
                note = "Fig. 8b: 'the error due to disturbances is negligible'"
                if md["max_abs_error_um"] > 100.0:
                    note += ("; lost at t = 2.5 s: delta_h pushes h past its bound "
                             "A_bw/psi = 72.6 µm, where no u_dot raises h")
                add(f"set {ps}, disturbed", "max abs(x - x_d), t >= 2 s", "µm", None,
                    md["max_abs_error_um"], note)
            dist_open = simulate(loop(dict(sw, disturbance_gain=1.0), open_loop=True)[0], law,
                                 20.0)
            w = dist_open.t >= 10.0
            add("open loop, disturbed", "max abs(y - y_d)", "µm", None,
                float(np.max(np.abs(dist_open.out[w, O_E]))), "Fig. 8a: 'highly disturbed'")
    return LetterRun(NAME, TITLE, CITATION, rows, _figures(nominal, open_tr, quick))


__all__ = ["CITATION", "DEFAULTS", "MPCLoop", "NAME", "PARAMETER_SETS", "SWITCHES", "TITLE",
           "Trajectory", "advance", "hysteresis_amplitude", "loop", "metrics", "plant",
           "reference", "run", "simulate"]


# Last step of the import: drop this module's cached kernels if its sources changed.
from .. import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
