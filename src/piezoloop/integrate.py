"""Butcher tableaux and the Python side of the fixed-step and adaptive drivers.

The numerical loops live in ``_kernels.py``; this module holds the frozen
tableau data, checks it, and names the step-size controller's constants.

References
----------
J. R. Dormand and P. J. Prince, "A family of embedded Runge-Kutta formulae",
J. Comput. Appl. Math. 6(1), 1980. Simulink's ``ode5`` is the fixed-step use
of the 5th-order weights; scipy's ``RK45`` the error-controlled one.
"""

from dataclasses import dataclass

import numpy as np

# Step-size controller constants (the values of scipy.integrate._ivp.rk).
SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0


@dataclass(frozen=True)
class ButcherTableau:
    """An explicit Runge-Kutta tableau that checks its own consistency.

    Parameters
    ----------
    a : (s, s) array, strictly lower triangular stage weights.
    b : (s,) array, weights of the propagated solution.
    c : (s,) array, stage nodes.
    order : int, order of the propagated solution.
    e : (s + 1,) array or None, error weights (b - b_hat, with the FSAL stage).
    P : (s + 1, 4) array or None, dense-output polynomial coefficients.
    """

    name: str
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    order: int
    e: np.ndarray | None = None
    P: np.ndarray | None = None

    def __post_init__(self):
        s = self.b.shape[0]
        if self.a.shape != (s, s) or self.c.shape != (s,):
            raise ValueError(f"{self.name}: inconsistent tableau shapes")
        if np.any(np.triu(self.a) != 0.0):
            raise ValueError(f"{self.name}: a must be strictly lower triangular (explicit)")
        if not np.allclose(self.a.sum(axis=1), self.c, rtol=0, atol=1e-14):
            raise ValueError(f"{self.name}: row sums of a must equal c")
        if abs(self.b.sum() - 1.0) > 1e-14:
            raise ValueError(f"{self.name}: sum(b) must be 1")
        if self.e is not None and abs(self.e.sum()) > 1e-14:
            raise ValueError(f"{self.name}: error weights must sum to 0")
        for arr in (self.a, self.b, self.c, self.e, self.P):
            if arr is not None:
                arr.setflags(write=False)


_DP_A = np.array([
    [0, 0, 0, 0, 0, 0, 0],
    [1 / 5, 0, 0, 0, 0, 0, 0],
    [3 / 40, 9 / 40, 0, 0, 0, 0, 0],
    [44 / 45, -56 / 15, 32 / 9, 0, 0, 0, 0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0, 0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0, 0],
    [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0],
], dtype=float)[:6, :6]
_DP_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
_DP_C = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
# b - b_hat over the six stages plus the FSAL stage f(t + dt, z_new)
_DP_E = np.array([71 / 57600, 0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40])
_DP_P = np.array([
    [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0, 0, 0, 0],
    [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
    [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
    [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
])

DORMAND_PRINCE = ButcherTableau("dormand-prince-5(4)", _DP_A, _DP_B, _DP_C, order=5, e=_DP_E, P=_DP_P)
"""Dormand-Prince 5(4): ``ode5`` when stepped at fixed dt, ``RK45`` adaptive."""

EULER = ButcherTableau("euler", np.zeros((1, 1)), np.ones(1), np.zeros(1), order=1)
"""Forward Euler, kept as a low-order control for the convergence tests."""

HEUN = ButcherTableau("heun", np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([0.5, 0.5]),
                      np.array([0.0, 1.0]), order=2)
"""Heun's method (explicit trapezoid), a second control for the order tests."""

CLASSIC_RK4 = ButcherTableau(
    "rk4",
    np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1.0, 0]], dtype=float),
    np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]), np.array([0, 0.5, 0.5, 1.0]), order=4)
"""The classical 4th-order Runge-Kutta method."""

FIXED_SOLVERS = {"ode5": DORMAND_PRINCE, "ode4": CLASSIC_RK4, "ode2": HEUN, "ode1": EULER}
"""Fixed-step schemes by their Simulink names."""
