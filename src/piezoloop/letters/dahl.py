"""Dahl hysteresis on a second-order stage (Flores and Rakotondrabe, IEEE L-CSS 2023),
reproduced from the authors' Simulink model ``Simulations/DhalObserverController.slx`` and
its parameter script ``Simulations/params.m`` (github.com/gfloresc/Dahl_control, commit
da57d40d1f35736b5a4deb2dce0acaddff8b075c).

The closed loop is assembled here from four blocks, each with its equations once:
the stage (:mod:`piezoloop.models.dahl`), the observer (:mod:`piezoloop.observers.dahl`),
the backstepping law (:mod:`piezoloop.laws.dahl_backstepping`) and the PID and SMC
baselines (:mod:`piezoloop.laws.dahl_baselines`). The loop is one record,
:class:`DahlLoop`, registered with :mod:`piezoloop.solvers`, and integrated by
``solvers.dopri`` at the model's RelTol 1e-3 with the force's step times 6, 12 and 22 s
on the output grid (breakpoints; Simulink's Step blocks are zero-crossing events there).

State (11): ``x1, x2, z`` (the stage in the loop), ``x1_hat, x2_hat, Delta_hat`` (the
observer), ``w`` (``Integrator`` [890], the integral of ``x1_hat - x1_d`` of the baselines),
``J`` (``Integrator`` [908], the integral of ``||eps||``), ``x1o, x2o, zo`` (the
``Open Loop system`` [818]). Discrete memory (3): the three Heaviside steps of ``F``,
switched in ``update`` at the major step that lands on their time, so no stage of a step
sees a jump inside it. Outputs (5): ``u`` (V), ``Delta`` (µm/s^2), ``||eps||``, ``x1_d``
(µm), ``F`` (the authors' force unit).
"""

from typing import NamedTuple

import numpy as np
from numba import njit

from .. import solvers
from .._kernels import ASSEMBLER
from ..laws.dahl_backstepping import BacksteppingLaw, backstepping_u
from ..laws.dahl_baselines import PIDLaw, SMCLaw, pid_u, smc_u
from ..models.dahl import INITIAL_STATE, SCRIPT, DahlStage, stage_rates, unknown_term
from ..observers.dahl import DahlObserver, observer_rates
from ..params import PiezoloopError
from . import LetterRun, Row

NAME = "dahl-2023"
TITLE = "Dahl hysteresis modeling and position control of piezoelectric digital manipulator"
CITATION = ("G. Flores and M. Rakotondrabe, \"Dahl hysteresis modeling and position control "
            "of piezoelectric digital manipulator\", IEEE Control Systems Letters, 2023 "
            "(README BibTeX of github.com/gfloresc/Dahl_control; volume, pages and DOI not "
            "verified; the numbers compared are those of the supplementary material's "
            "figures). Model: Simulations/DhalObserverController.slx and params.m, commit "
            "da57d40.")

SWITCHES = {
    "nominal_k": "'script' (default): k_1 = 3000, k_2 = 1500, params.m lines 34-35, the "
                 "commented [NORMAL] gains; 'table': the supplement's Table II k_1 = 25, "
                 "k_2 = 14 (D1). The PID's k_p = k_1 k_2 + 1, k_d = k_1 + k_2 follow.",
    "variations_l2": "'script' (default): Cinf(2) = 7e7, params.m line 54; 'table': the "
                     "supplement's Table V l_2 = 1e3 (D2).",
    "beta_overwrite": "True (default): params.m line 65 sets beta = 5000 (the SMC gain) "
                      "after line 14's 121.9874, and the nominal and open-loop Dahl states "
                      "read it; False: beta = 121.9874 of Table I (D3). beta_pert = 170.78 "
                      "either way (line 26 runs before the overwrite).",
    "open_loop_delta": "'closed_loop' (default): the open-loop plant's Delta is the "
                       "'Delta' Goto, computed from the closed-loop plant's x2 and z; "
                       "'own_states': from the open-loop plant's own x2, z (D4).",
    "pid_ki": "'script' (default): Kint = 0.01 Kprop, params.m line 60; 'table': the "
              "supplement's Table III k_i = 0.001 k_1 (D5).",
}

T_END = 30.0                     # StopTime of configSet0.xml
T_QUICK = 8.0                    # the tests' horizon: the first force step and 2 s after it
DT_OUT = 1e-4                    # recording grid (s), also the largest step: resolves the
                                 # peaks after the steps (1e-3 s read 0.0083 for 0.0116)
RTOL = 1e-3                      # RelTol of configSet0.xml
ATOL = 1e-6                      # AbsTol 'auto' starts at 1e-6 (MathWorks' doc)
STEP_TIMES = (6.0, 12.0, 22.0)   # Step, Step1, Step2 of [676], Before 0, After 1
FREQ = 2.0 * np.pi / 10.0        # params.m line 11

# observer and law gains, verbatim from params.m (line numbers in the names' docs)
SCRIPT_NORMAL = dict(k_1=300 * 10 ** 1, k_2=150 * 10 ** 1, l_1=2000.0, l_2=1e6,
                     l_3=300 * 10 ** 3, l_4=0.10, epsilon=0.0001)
"""The commented "[NORMAL]" set: kx, kx_dot lines 34-35; kpert, kstate, epsilon, Cinf
lines 45-48."""
SCRIPT_VARIATIONS = dict(k_1=450 * 10 ** 1, k_2=400 * 10 ** 1, l_1=1000.0, l_2=7000 * 10 ** 4,
                         l_3=80 * 10 ** 1, l_4=2 * 10 ** 1, epsilon=0.001)
"""The active "[WITH VARIABLE PARAMS]" set: kx, kx_dot lines 38-39; kpert, kstate,
epsilon, Cinf lines 51-54."""
TABLE_II_K = dict(k_1=25.0, k_2=14.0)
"""The supplement's Table II backstepping gains (its l_1..l_4, epsilon equal the script's
[NORMAL] ones)."""
TABLE_V_L2 = 1e3
"""The supplement's Table V l_2 (the rest of Table V equals the script's active set)."""
SMC = dict(beta=5000.0, alpha_1=3.0, alpha_2=1.0)
"""alpha1, alpha2, beta of params.m lines 63-65 (Table III)."""
BETA_OVERWRITE = 5000.0          # params.m line 65

LAW_BACKSTEPPING, LAW_PID, LAW_SMC = 0, 1, 2
LAWS = {"proposed": LAW_BACKSTEPPING, "pid": LAW_PID, "smc": LAW_SMC}

# the exogenous force of chart_191: F = 100 (1 + sum a_i exp(-b_i (t - s_i)) H(t - T_i))
F_0 = 100.0
F_AMPLITUDES = (0.5, 0.8, 0.56)
F_DECAYS = (0.08, 0.05, 0.03)
F_SHIFTS = (0.03, 1.0, 1.3)


class DahlLoop(NamedTuple):
    """The closed loop of the Dahl letter: every block's record and the loop's wiring.

    Parameters
    ----------
    plant : DahlStage
        The stage in the loop (``Manual Switch`` [900]/[904] select it).
    model : DahlStage
        The nominal stage: the open-loop plant, and the ``Delta`` Goto's parameters.
    observer : DahlObserver
        The observer (nominal model, gains).
    backstepping : BacksteppingLaw
        The proposed law.
    pid : PIDLaw
        The PID baseline.
    smc : SMCLaw
        The SMC baseline.
    law : int
        ``LAW_BACKSTEPPING``, ``LAW_PID`` or ``LAW_SMC``: which command drives the plant.
    open_loop_own : int
        1: the open-loop plant's Delta from its own states; 0: from the closed loop's.
    freq : float
        Reference frequency (rad/s): ``x1_d = 80 sin(freq t)`` (chart_70).
    """

    plant: DahlStage
    model: DahlStage
    observer: DahlObserver
    backstepping: BacksteppingLaw
    pid: PIDLaw
    smc: SMCLaw
    law: int
    open_loop_own: int
    freq: float


@njit(**ASSEMBLER)
def _force(t, mem):
    """``F(t)`` of chart_191 with the Heaviside steps held in ``mem``."""
    dist = 0.0
    for i in range(3):
        dist += F_AMPLITUDES[i] * np.exp(-F_DECAYS[i] * (t - F_SHIFTS[i])) * mem[i]
    return F_0 * (dist + 1.0)


@njit(**ASSEMBLER)
def _signals(s, t, z, mem):
    """The loop's algebraic signals at ``(t, z)``: reference, force, Delta, command, norm(eps)."""
    # (1) reference, chart_70
    x1_d = 80.0 * np.sin(s.freq * t)
    x1_d_dot = 80.0 * s.freq * np.cos(s.freq * t)
    x1_d_ddot = -80.0 * s.freq ** 2 * np.sin(s.freq * t)
    # (2) the unknown term of the stage in the loop, chart_191
    F = _force(t, mem)
    Delta = unknown_term(s.plant, z[1], z[2], F)
    # (3) the command (Control [368]: Manual Switch [867] picks the law)
    if s.law == LAW_BACKSTEPPING:
        u = backstepping_u(s.backstepping, z[3], z[4], z[5], x1_d, x1_d_dot, x1_d_ddot)
    elif s.law == LAW_PID:
        u = pid_u(s.pid, z[3], z[4], z[6], x1_d, x1_d_dot)
    else:
        u = smc_u(s.smc, z[3], z[4], z[6], x1_d, x1_d_dot, x1_d_ddot)
    # (4) the tracking error norm, chart_183, on the true states
    eps_norm = np.sqrt((z[0] - x1_d) ** 2 + (z[1] - x1_d_dot) ** 2)
    return x1_d, x1_d_dot, F, Delta, u, eps_norm


@njit(**ASSEMBLER)
def _rhs(s, t, z, mem, dz):
    x1_d, x1_d_dot, F, Delta, u, eps_norm = _signals(s, t, z, mem)
    # (1) the stage in the loop
    dz[0], dz[1], dz[2] = stage_rates(s.plant, z[0], z[1], z[2], u, Delta)
    # (2) the observer, from y = x1 and u
    dz[3], dz[4], dz[5] = observer_rates(s.observer, z[0], z[3], z[4], z[5], u)
    # (3) Integrator [890] (the baselines' integral) and Integrator [908] (the score)
    dz[6] = z[3] - x1_d
    dz[7] = eps_norm
    # (4) Open Loop system [818]: u = Gain [837] (1) x1_d, on the nominal stage
    if s.open_loop_own == 1:
        Delta_o = unknown_term(s.model, z[9], z[10], F)
    else:
        Delta_o = unknown_term(s.model, z[1], z[2], F)   # the 'Delta' Goto
    dz[8], dz[9], dz[10] = stage_rates(s.model, z[8], z[9], z[10], x1_d, Delta_o)


@njit(**ASSEMBLER)
def _update(s, t, z, mem, out):
    # (1) Step blocks: After = 1 from their time on, held over the next major step
    for i in range(3):
        mem[i] = 1.0 if t >= STEP_TIMES[i] * (1.0 - 1e-14) else 0.0
    x1_d, x1_d_dot, F, Delta, u, eps_norm = _signals(s, t, z, mem)
    out[0] = u
    out[1] = Delta
    out[2] = eps_norm
    out[3] = x1_d
    out[4] = F


solvers.register(DahlLoop, _rhs, _update)


@njit(cache=True, nogil=True)
def simulate_loop(s, z0, t_out, mem, rtol, atol, h_max, max_steps):
    """The loop ``s`` from ``z0`` onto the times ``t_out`` (``solvers.dopri``)."""
    return solvers.dopri(s, z0, t_out, mem, 5, rtol, atol, h_max, max_steps)


@njit(cache=True, nogil=True)
def simulate_loop_stiff(s, z0, t_end, dt_out, mem, tab, rtol, atol, dt_max, max_steps):
    """The loop ``s`` from ``z0`` on the grid ``k dt_out`` by the generic Rosenbrock driver
    (``solvers.rosenbrock_grid``; ``tab = solvers.rosenbrock_tableau(integrate.RODAS5P)``,
    finite-difference Jacobian). Returns ``(t, Z, Y, counters, status)``."""
    return solvers.rosenbrock_grid(s, z0, 0.0, t_end, dt_out, mem, 5, tab, rtol, atol, dt_max,
                                   max_steps)


class DahlRun(NamedTuple):
    """One simulated case: the recording (µm, µm/s, V, s) and the solver's counters."""

    t: np.ndarray
    Z: np.ndarray
    u: np.ndarray
    Delta: np.ndarray
    eps_norm: np.ndarray
    x1_d: np.ndarray
    F: np.ndarray
    accepted: int
    rejected: int


def build(case="nominal", law="proposed", *, nominal_k="script", variations_l2="script",
          beta_overwrite=True, open_loop_delta="closed_loop", pid_ki="script"):
    """The :class:`DahlLoop` of ``case`` ('nominal' or 'variations') under ``law``
    ('proposed', 'pid' or 'smc'), with the switches of :data:`SWITCHES`."""
    _check(case, ("nominal", "variations"), "case")
    _check(law, tuple(LAWS), "law")
    _check(nominal_k, ("script", "table"), "nominal_k")
    _check(variations_l2, ("script", "table"), "variations_l2")
    _check(open_loop_delta, ("closed_loop", "own_states"), "open_loop_delta")
    _check(pid_ki, ("script", "table"), "pid_ki")
    if not isinstance(beta_overwrite, bool):
        raise PiezoloopError(f"beta_overwrite: expected True or False, got {beta_overwrite!r}")
    nominal = SCRIPT._replace(beta=BETA_OVERWRITE) if beta_overwrite else SCRIPT
    if case == "nominal":
        g = dict(SCRIPT_NORMAL, **(TABLE_II_K if nominal_k == "table" else {}))
        plant = nominal
    else:
        g = dict(SCRIPT_VARIATIONS, **({"l_2": TABLE_V_L2} if variations_l2 == "table" else {}))
        plant = SCRIPT.varied()          # from line 14's beta: computed before line 65
    g = {k: float(v) for k, v in g.items()}   # one record type for every case: one compile
    k_p, k_d = g["k_1"] * g["k_2"] + 1.0, g["k_1"] + g["k_2"]     # params.m lines 58-59
    k_i = 0.01 * k_p if pid_ki == "script" else 0.001 * g["k_1"]
    # observer and laws on the nominal model (D6); A_x and d do not depend on beta
    return DahlLoop(
        plant=plant, model=nominal,
        observer=DahlObserver.of(SCRIPT, g["l_1"], g["l_2"], g["l_3"], g["l_4"], g["epsilon"]),
        backstepping=BacksteppingLaw.of(SCRIPT, g["k_1"], g["k_2"]),
        pid=PIDLaw(d=SCRIPT.d, k_p=k_p, k_d=k_d, k_i=k_i),
        smc=SMCLaw.of(SCRIPT, **SMC), law=int(LAWS[law]),
        open_loop_own=int(open_loop_delta == "own_states"), freq=FREQ)


def _check(value, choices, name):
    if value not in choices:
        raise PiezoloopError(f"{name}: expected one of {', '.join(map(repr, choices))}, "
                             f"got {value!r}")


def simulate(loop, t_end=T_END, *, rtol=RTOL, atol=ATOL, dt_out=DT_OUT, max_steps=10 ** 8):
    """Integrate ``loop`` over ``[0, t_end]`` s; a :class:`DahlRun`.

    The output grid is ``k dt_out`` (exact multiples, so 6, 12 and 22 s are on it: the
    force's steps are breakpoints). PiezoloopError if the solver fails.
    """
    n = int(round(t_end / dt_out))
    t = np.arange(n + 1) * dt_out
    x0 = np.array(INITIAL_STATE)
    z0 = np.concatenate([x0, np.zeros(5), x0])
    Z, Y, acc, rej, status = simulate_loop(loop, z0, t, np.zeros(3), rtol, atol, 0.0, max_steps)
    if status != solvers.STATUS_OK:
        raise PiezoloopError(f"the Dahl loop stopped (solver status {status}) near "
                             f"t = {t[np.flatnonzero(np.isfinite(Z[:, 0]))[-1]]:.4g} s")
    return DahlRun(t=t, Z=Z, u=Y[:, 0], Delta=Y[:, 1], eps_norm=Y[:, 2], x1_d=Y[:, 3],
                   F=Y[:, 4], accepted=int(acc), rejected=int(rej))


def window_peak(t, e, start, width=0.5):
    """Largest ``e`` over ``start <= t < start + width``."""
    w = (t >= start) & (t < start + width)
    return float(np.max(e[w]))


def away_from_events(t, settle=0.5, reversals=True):
    """Mask of the times at least ``settle`` s after the start, after each force step and
    (``reversals``) around each reversal of the reference's velocity, 2.5 + 5 k s, where
    ``sgn(x2)`` in ``Delta`` flips the hysteresis force."""
    keep = t >= settle
    for T in STEP_TIMES:
        keep &= ~((t >= T) & (t < T + settle))
    if reversals:
        for T in REVERSALS:
            keep &= ~((t >= T - settle) & (t < T + settle))
    return keep


REVERSALS = tuple(2.5 + 5.0 * k for k in range(6))
"""The reference's velocity reversals (s): ``x1_d_dot = 0`` at ``freq t = pi/2 + k pi``."""

# the numbers compared: the (0.25, 5, 60, 0.85 and 0.018), and a few read off the
# supplement's figures comparacion_solo.pdf and error_parameter_variations.pdf (the note
# says which); each read-off value is good to about one line width (+-0.0005 µm)
PUBLISHED = {
    ("nominal", "proposed"): 0.25,
    ("nominal", "smc"): 5.0,
    ("nominal", "pid"): 60.0,
    ("variations", "proposed"): 0.85,
}
PUBLISHED_STEP_PEAKS = {6.0: 0.0117, 12.0: 0.0173, 22.0: 0.0113}
PUBLISHED_REVERSAL_PEAK = 0.002
PUBLISHED_MAX_AFTER_START = 0.018
PUBLISHED_VARIATIONS_RIPPLE = 0.015
READ_OFF = "read off the supplement's figure {}"


def run(*, quick=False, **switches):
    """The letter's cases (nominal: proposed, PID, SMC; variations: proposed), their rows
    and figures. ``quick`` stops at :data:`T_QUICK` s: the integrals are then over that
    horizon and carry no published value; the rows of events after it are left out."""
    unknown = set(switches) - set(SWITCHES)
    if unknown:
        raise PiezoloopError(f"unknown switch {sorted(unknown)[0]!r}; choose from "
                             f"{', '.join(SWITCHES)}")
    t_end = T_QUICK if quick else T_END
    runs = {key: simulate(build(*key, **switches), t_end) for key in PUBLISHED}
    span = f"0-{t_end:g} s"
    rows = []
    for (case, law), r in runs.items():
        rows.append(Row(NAME, f"{case}/{law}", f"integral of norm(eps) over {span}", "µm",
                        None if quick else PUBLISHED[(case, law)], float(r.Z[-1, 7]),
                        f"quick: the letter's is over 0-{T_END:g} s" if quick else
                        "Integrator [908], a state of the loop"))
    r = runs[("nominal", "proposed")]
    fig_n = READ_OFF.format("comparacion_solo")
    for T, pub in PUBLISHED_STEP_PEAKS.items():
        if T < t_end:
            rows.append(Row(NAME, "nominal/proposed", f"peak norm(eps) in the 0.5 s after the "
                            f"force step at {T:g} s", "µm", pub,
                            window_peak(r.t, r.eps_norm, T), fig_n))
    rows.append(Row(NAME, "nominal/proposed", "largest peak norm(eps) at the velocity reversals",
                    "µm", PUBLISHED_REVERSAL_PEAK,
                    max(window_peak(r.t, r.eps_norm, T - 0.05, 0.4) for T in REVERSALS
                        if T + 0.4 < t_end), fig_n))
    rows.append(Row(NAME, "nominal/proposed", "max norm(eps) for t >= 0.1 s (steps included)",
                    "µm", PUBLISHED_MAX_AFTER_START, float(np.max(r.eps_norm[r.t >= 0.1])),
                    "the issue: below about 0.018"))
    rows.append(Row(NAME, "nominal/proposed", "max norm(eps) away from the steps and reversals",
                    "µm", None, float(np.max(r.eps_norm[away_from_events(r.t)])),
                    "the figure's line lies on 0"))
    rv = runs[("variations", "proposed")]
    rows.append(Row(NAME, "variations/proposed", "max norm(eps) away from the steps and "
                    "reversals (the ripple)", "µm", PUBLISHED_VARIATIONS_RIPPLE,
                    float(np.max(rv.eps_norm[away_from_events(rv.t)])),
                    READ_OFF.format("error_parameter_variations")))
    rows.append(Row(NAME, "nominal/open-loop", "max abs(x1o - x1_d)", "µm", None,
                    float(np.max(np.abs(r.Z[:, 8] - r.x1_d))),
                    "the open-loop stage barely moves (k_p/m_p = 1.4e5 against d u)"))
    rows.append(Row(NAME, "nominal/proposed", "max abs(Delta_hat - Delta) away from the steps "
                    "and reversals", "µm/s^2", None,
                    float(np.max(np.abs(r.Z[:, 5] - r.Delta)[away_from_events(r.t)])), ""))
    figures = [(f"{NAME}-tracking.png", lambda: _fig_tracking(runs)),
               (f"{NAME}-delta.png", lambda: _fig_delta(runs)),
               (f"{NAME}-comparison.png", lambda: _fig_comparison(runs)),
               (f"{NAME}-map.png", lambda: _fig_map(runs))]
    return LetterRun(name=NAME, title=TITLE, citation=CITATION, rows=rows, figures=figures)


def _thin(r, every=10):
    """Every ``every``-th row of a run, for the figures (1 ms between points); ``eps_norm``
    is the largest of each block, so that the peaks after the steps stay visible."""
    eps = np.maximum.reduceat(r.eps_norm, np.arange(0, r.t.size, every))
    return r._replace(t=r.t[::every], Z=r.Z[::every], u=r.u[::every], Delta=r.Delta[::every],
                      eps_norm=eps, x1_d=r.x1_d[::every], F=r.F[::every])


def _fig_tracking(runs):
    from ..plots import plt
    r = _thin(runs[("nominal", "proposed")])
    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    ax[0].plot(r.t, r.Z[:, 0] - r.x1_d)
    ax[0].set_ylabel("eps1 = x1 - x1_d (µm)")
    ax[1].plot(r.t, r.Z[:, 1] - 80 * FREQ * np.cos(FREQ * r.t))
    ax[1].set_ylabel("eps2 = x2 - x2_d (µm/s)")
    ax[1].set_xlabel("t (s)")
    for a in ax:
        a.set_ylim(-0.05, 0.05)
        a.grid(True)
    ax[0].set_title("Dahl letter, nominal, proposed law: tracking errors (zoom)")
    fig.tight_layout()
    return fig


def _fig_delta(runs):
    from ..plots import plt
    r = _thin(runs[("nominal", "proposed")])
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(r.t, r.Delta, label="Delta")
    ax[0].plot(r.t, r.Z[:, 5], "--", label="Delta_hat")
    ax[0].set_ylabel("µm/s^2")
    ax[0].legend()
    ax[1].plot(r.t, r.F / SCRIPT.m_p)
    ax[1].set_ylabel("F/m_p")
    for a in ax:
        a.set_xlabel("t (s)")
        a.grid(True)
    fig.tight_layout()
    return fig


def _fig_comparison(runs):
    from ..plots import plt
    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(7, 5.5))
    for (case, law), r in runs.items():
        r = _thin(r)
        ax[0].semilogy(r.t, np.maximum(r.eps_norm, 1e-8), label=f"{case}/{law}", lw=0.8)
        ax[1].semilogy(r.t, np.maximum(r.Z[:, 7], 1e-8), label=f"{case}/{law}")
    ax[0].set_ylabel("norm(eps) (µm)")
    ax[1].set_ylabel("integral of norm(eps)")
    ax[1].set_xlabel("t (s)")
    ax[0].legend(fontsize=8)
    for a in ax:
        a.grid(True)
    fig.tight_layout()
    return fig


def _fig_map(runs):
    from ..plots import plt
    r = _thin(runs[("nominal", "proposed")])
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(r.t, r.u)
    ax[0].set_xlabel("t (s)")
    ax[0].set_ylabel("u (V)")
    ax[1].plot(r.x1_d, r.Z[:, 0], label="closed loop")
    ax[1].plot(r.x1_d, r.Z[:, 8], label="open loop (u = x1_d V)")
    ax[1].set_xlabel("y_d (µm)")
    ax[1].set_ylabel("y (µm)")
    ax[1].legend()
    for a in ax:
        a.grid(True)
    fig.tight_layout()
    return fig


def study(echo=print):
    """The switches and the tolerance, one at a time: ``python -m piezoloop.letters.dahl``
    prints the integral of norm(eps) over 0-30 s and the solver's accepted steps of each
    case under each (docs/letters.md, the Dahl letter). Minutes: the SMC at rtol 1e-4 alone takes
    about 10^7 steps."""
    cases = [
        ("as shipped", {}, list(PUBLISHED)),
        ("nominal_k=table", {"nominal_k": "table"}, [("nominal", "proposed"),
                                                    ("nominal", "pid")]),
        ("variations_l2=table", {"variations_l2": "table"}, [("variations", "proposed")]),
        ("beta_overwrite=False", {"beta_overwrite": False}, [("nominal", "proposed"),
                                                            ("nominal", "smc"),
                                                            ("nominal", "pid")]),
        ("open_loop_delta=own_states", {"open_loop_delta": "own_states"},
         [("nominal", "proposed")]),
        ("pid_ki=table", {"pid_ki": "table"}, [("nominal", "pid")]),
    ]
    echo("| switch | case | rtol | integral of norm(eps), 0-30 s | max norm(eps) away | "
         "accepted steps |")
    echo("| --- | --- | --- | --- | --- | --- |")

    def line(label, key, rtol, **kw):
        r = simulate(build(*key, **kw), rtol=rtol, atol=ATOL * rtol / RTOL)
        echo(f"| {label} | {'/'.join(key)} | {rtol:g} | {r.Z[-1, 7]:.4g} | "
             f"{np.max(r.eps_norm[away_from_events(r.t)]):.3g} | {r.accepted} |")

    for label, kw, keys in cases:
        for key in keys:
            line(label, key, RTOL, **kw)
    for key in PUBLISHED:
        line("as shipped", key, 1e-4 if key[1] == "smc" else 1e-6)


if __name__ == "__main__":
    study()


# Last step of the import: drop this module's cached kernels if its sources changed.
from .. import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
