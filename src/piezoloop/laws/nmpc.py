"""The nonlinear MPC of Flores, Aldana and Rakotondrabe (2022) on the hysteresis state h.

Notation (units: h, h_d in µm, u in V, u_dot = v in V/s, T_s in s)::

    h_d   = ((A - kappa_1) x_tilde + A x_d - x_d_dot + B d_p u) / B          (15)
    min over (v_k, v_{k+1}):  J = sum_{i=1..p} (w_y (h_{k+i} - h_d,k))^2       (17), as coded
                                  + w_du sum_{i=0..p-1} v_{k+i}^2
    v_{k+i} = v_{k+1} for i >= m (control horizon m = 2, prediction horizon p = 10)
    h_{i+1} = h_i + T_s f(h_i, u, v_i)                 forward Euler (the letter, Sec. IV.B.1)
    h_{i+1} = h_i + T_s/2 (f(h_i, u, v_i) + f(h_{i+1}, u, v_i))   implicit trapezoid (the toolbox)
    f(h, u, v) = v (A_bw - |h| Phi(u, v, h))                                  (1), the plant's (G1)

``u`` is held at ``u_k`` across the horizon as shipped (``StateFunction.m`` takes it as a
parameter); ``u_integrated`` integrates ``u_{i+1} = u_i + T_s v_i`` instead (the letter's
(18), ``h_{k+1} = f(h_k, u_k, u_{k+1})``, leaves it open). The printed cost (17),
``sum_{i=0}^{m-1} ||v_{k+i}||_Q^2 + sum_{i=1}^{p} ||h_{k+i} - h_d||_R^2`` with
``Q = 1e-4 I``, ``R = 2 I``, differs from the coded one in two places: the toolbox squares
the output weight (``(2 e)^2 = 4 e^2``, ``Weights.OutputVariables = 2.0``) and the custom
cost ``CostFunctionSimulink.m`` weights all ``p`` rows of the MV, not the ``m`` moves.

Sources (github.com/gfloresc/MPC_Gen_Bouc-Wen, commit bf4de4c3cf53): ``piezo_main.m`` lines
13-18 (``Ts = 0.005``, ``p = 10``, ``ControlHorizon = 2``), 22 (``OutputVariables = 2.0``),
23 (``ManipulatedVariablesRate = 0.0``), 28 (``IsContinuousTime = true``), 34-35 (the custom
cost added to the standard one), 59 (``kappa = 500``); ``CostFunctionSimulink.m`` (``a =
0.0001``, ``Q = a*eye(p,p)``, ``J = U1'*Q*U1`` with ``U1 = U(1:p)``); ``StateFunction.m``
(``hdot = udot*(Abw - abs(h)*Phi)``); chart ``hd`` of ``PiezoMPC2_17.slx`` (eq. (15)).

**The discretisation.** The letter says forward Euler; the shipped controller declares a
continuous-time model, which MATLAB's ``nlmpc`` "automatically discretizes ... using the
implicit trapezoidal rule" (MathWorks, *Specify prediction model for nonlinear MPC*).
Both are here (``trapezoid``). For ``n_bw = 1`` the rate ``f`` is affine in ``h`` on each
side of ``h = 0``, so the implicit step is solved exactly per side (the side whose solution
has that side's sign; if neither does, the Euler predictor's side), with ``f`` read off
the plant's own kernel (``models.generalized_bouc_wen.generalized_bouc_wen_rate``) at two points of the side:
no second copy of (G1).

**The optimiser.** ``scipy.optimize.least_squares`` (Levenberg-Marquardt) on the
residual vector ``r`` with ``J = r' r``, evaluated by the compiled :func:`residuals`; the
MV is unconstrained as shipped (no bounds are set in ``piezo_main.m``). fmincon's SQP
iterates (``UseSuboptimalSolution = true``, ``MaxIter = 1000``) cannot be replayed; the
aim is the optimum.

References
----------
G. Flores, N. Aldana and M. Rakotondrabe, "Model predictive control based on the
generalized Bouc-Wen model for piezoelectric actuators in robotic hand with only
position measurements", *IEEE Control Syst. Lett.* 6, 2186-2191, 2022,
doi:10.1109/LCSYS.2021.3136456, eqs. (15)-(19) and Section V.
"""

from typing import NamedTuple

import numpy as np
from numba import njit

from .. import _kernels as K
from ..models.generalized_bouc_wen import generalized_bouc_wen_rate


class NMPC(NamedTuple):
    """The NMPC's settings, as shipped (``piezo_main.m``, ``CostFunctionSimulink.m``).

    Parameters
    ----------
    T_s : float
        Sample time, s (``Ts = 0.005``).
    p : int
        Prediction horizon, samples (10).
    m : int
        Control horizon, free moves (2); the last move is held to the end of the horizon.
    w_y : float
        Output weight (2.0).
    w_du : float
        Weight of the MV ``u_dot``, (µm s/V)^2 (1e-4).
    w_y_squared : bool
        True (the toolbox's standard cost, as shipped): the output term is ``(w_y e)^2``;
        False: ``w_y e^2``, the letter's ``R = diag(2, ..., 2)``.
    mv_over_moves : bool
        False (``CostFunctionSimulink.m``, as shipped): ``w_du v^2`` over the ``p`` rows of
        the horizon; True (the letter's (17)): over the ``m`` moves only.
    trapezoid : bool
        Implicit trapezoidal prediction (the toolbox's, as shipped) instead of forward Euler.
    u_integrated : bool
        Integrate ``u`` over the horizon instead of holding it at ``u_k`` (as shipped).
    """

    T_s: float = 0.005
    p: int = 10
    m: int = 2
    w_y: float = 2.0
    w_du: float = 1e-4
    w_y_squared: bool = True
    mv_over_moves: bool = False
    trapezoid: bool = True
    u_integrated: bool = False

    def n_residuals(self):
        return self.p + (self.m if self.mv_over_moves else self.p)


def law_model(model):
    """The ``_kernels.LawModel`` of a :class:`~piezoloop.models.GeneralizedBoucWen` (for (15))."""
    return K.LawModel(model.d_p, model.A_bw, model.B_bw, model.G_bw, -1.0 / model.tau,
                      1.0 / model.tau)


def coded_gains(kappa_1):
    """The ``_kernels.LawGains`` that make ``published_law``'s h_d the coded (15), (A - kappa_1).

    (15) is the first paper's (8) with the coded sign of kappa_1; it is computed once, by
    ``_kernels.published_law`` with ``-kappa_1`` in its slot (as ``published-as-coded``
    does). The other gains only enter that law's u_dot, which is not used.
    """
    return K.LawGains(-float(kappa_1), *([0.0] * (len(K.LawGains._fields) - 1)))


@njit(**K.JIT)
def virtual_control(y, u, x_d, x_d_dot, lm, lg):
    """h_d of (15), µm, from the position ``y`` (µm), ``u`` (V), the reference (µm, µm/s)."""
    return K.published_law(y, 0.0, u, x_d, x_d_dot, lm, lg)[1]


@njit(**K.INLINE)
def _side(u, v, sigma, pk):
    """(a, b) with f(h, u, v) = a + b h on the side sgn(h) = sigma (n_bw = 1)."""
    f1 = generalized_bouc_wen_rate(sigma, u, v, pk)
    f2 = generalized_bouc_wen_rate(2.0 * sigma, u, v, pk)
    b = (f2 - f1) * sigma
    return f1 - b * sigma, b


@njit(**K.JIT)
def step(law, h, u, v, pk):
    """One prediction step of the NMPC's model: h at the next sample (µm).

    Forward Euler, or the implicit trapezoid solved exactly on the side of h = 0 whose
    solution lies on that side (n_bw = 1; the Euler predictor's side if neither does).
    """
    T = law.T_s
    f0 = generalized_bouc_wen_rate(h, u, v, pk)
    h_euler = h + T * f0
    if not law.trapezoid:
        return h_euler
    c = h + 0.5 * T * f0
    first = 1.0 if h_euler >= 0.0 else -1.0
    for sigma in (first, -first):
        a, b = _side(u, v, sigma, pk)
        h1 = (c + 0.5 * T * a) / (1.0 - 0.5 * T * b)
        if h1 * sigma >= 0.0:
            return h1
    a, b = _side(u, v, first, pk)
    return (c + 0.5 * T * a) / (1.0 - 0.5 * T * b)


@njit(**K.INLINE)
def predict(law, h0, u0, v0, v1, pk, hs):
    """The predicted h_{k+1} .. h_{k+p} into ``hs`` (µm) for the moves (v0, v1), V/s."""
    h = h0
    u = u0
    for i in range(law.p):
        v = v0 if i < law.m - 1 else v1
        h = step(law, h, u, v, pk)
        if law.u_integrated:
            u += law.T_s * v
        hs[i] = h


@njit(**K.JIT)
def residuals(law, h0, u0, h_d, v0, v1, pk, r):
    """The residuals ``r`` with J = r'r (the coded or printed cost (17)); returns J.

    Rows 0..p-1: the output term; then the MV term (p rows as coded, m as printed).
    Only ``m = 2`` (the letter's) is implemented: ``v0`` at row 0, ``v1`` from row 1 on.
    """
    p = law.p
    predict(law, h0, u0, v0, v1, pk, r)
    w = law.w_y if law.w_y_squared else np.sqrt(law.w_y)
    q = np.sqrt(law.w_du)
    n_mv = law.m if law.mv_over_moves else p
    J = 0.0
    for i in range(p):
        r[i] = w * (r[i] - h_d)
        J += r[i] * r[i]
    for i in range(n_mv):
        r[p + i] = q * (v0 if i < law.m - 1 else v1)
        J += r[p + i] * r[p + i]
    return J


def solve(law, h0, u0, h_d, pk, guess):
    """The optimal moves ``(v_k, v_{k+1})`` (V/s) from the measured ``h0`` (µm), ``u0`` (V).

    ``least_squares`` (Levenberg-Marquardt, MINPACK; ``benchmarks/letter_mpc.py`` times it
    against the trust-region method and SLSQP) from the warm start ``guess`` (the previous
    solution, shifted). Returns ``(moves, J)``. The cost has kinks where a move crosses 0
    (the sgn(u_dot) terms of Phi); restarting from each quadrant whenever a move ends at 0
    changed none of the 40 s results (docs/letters.md, the MPC letter), so it is not done.
    """
    from scipy.optimize import least_squares

    r = np.empty(law.n_residuals())

    def fun(v):
        residuals(law, h0, u0, h_d, v[0], v[1], pk, r)
        return r.copy()

    sol = least_squares(fun, np.asarray(guess, dtype=float), method="lm", x_scale=100.0,
                        xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=1000)
    return sol.x, 2.0 * sol.cost


__all__ = ["NMPC", "coded_gains", "law_model", "predict", "residuals", "solve", "step",
           "virtual_control"]


# Last step of the import: drop this module's cached kernels if its sources changed.
from .. import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
