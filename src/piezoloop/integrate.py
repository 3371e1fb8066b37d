"""Butcher tableaux and the Python side of the fixed-step and adaptive drivers.

The numerical loops live in ``solvers.py`` (the fixed-step driver of every loop) and
``_kernels.py`` (the continuous loop's adaptive and Rosenbrock drivers); this module holds
the frozen tableau data, checks it, and names the step-size controller's constants.

References
----------
J. R. Dormand and P. J. Prince, "A family of embedded Runge-Kutta formulae",
J. Comput. Appl. Math. 6(1), 1980. Simulink's ``ode5`` is the fixed-step use
of the 5th-order weights; scipy's ``RK45`` the error-controlled one.
"""

import math
from dataclasses import dataclass

import numpy as np

# Step-size controller constants (the values of scipy.integrate._ivp.rk).
SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0


def _nested_tuple(x):
    """A 1-D or 2-D array as (nested) tuples of Python floats."""
    return tuple(map(float, x)) if x.ndim == 1 else tuple(_nested_tuple(row) for row in x)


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
    unroll : bool, hand the kernels tuples (:attr:`stages`), whose loops unroll.
    """

    name: str
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    order: int
    e: np.ndarray | None = None
    P: np.ndarray | None = None
    unroll: bool = False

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

    @property
    def stages(self):
        """``(a, b, c)`` as the compiled drivers take them: nested tuples of floats if
        ``unroll``, else the arrays.

        A tuple's length is part of its numba type, so with tuples the stage loops
        of ``solvers.fixed`` have trip counts known when compiled and
        LLVM unrolls them (with arrays ode5 is about 1.2x slower,
        docs/performance.md). Each tuple shape is a compilation of its own (one to
        three minutes cold), so only the production method, Dormand-Prince, is
        unrolled; the low-order controls share one compiled loop over arrays.
        """
        if not self.unroll:
            return self.a, self.b, self.c
        return tuple(_nested_tuple(x) for x in (self.a, self.b, self.c))

    @property
    def adaptive_stages(self):
        """``(a, b, c, e, P)`` as nested tuples of floats, for ``_kernels.integrate_adaptive``."""
        if self.e is None or self.P is None:
            raise ValueError(f"{self.name}: no error weights or dense output")
        return tuple(_nested_tuple(x) for x in (self.a, self.b, self.c, self.e, self.P))

    @property
    def stability_polynomial(self):
        """Coefficients ``gamma_0 .. gamma_s`` of R(z), lowest power first.

        ``R(z) = 1 + z b^T (I - z a)^-1 1 = sum_k gamma_k z^k`` with
        ``gamma_0 = 1`` and ``gamma_k = b^T a^(k-1) 1``: one step of the method
        on ``z' = lambda z`` multiplies ``z`` by ``R(dt lambda)``. For an
        explicit tableau ``a`` is nilpotent, so R is a polynomial of degree s.
        """
        gamma = [1.0]
        v = np.ones(self.b.shape[0])
        for _ in range(self.b.shape[0]):
            gamma.append(float(self.b @ v))
            v = self.a @ v
        return np.array(gamma)

    def stability_function(self, z):
        """R(z) of :attr:`stability_polynomial`, for complex ``z`` (array or scalar)."""
        z = np.asarray(z, dtype=complex)
        acc = np.zeros_like(z)
        for g in self.stability_polynomial[::-1]:   # Horner
            acc = acc * z + g
        return acc

    @property
    def real_stability_boundary(self):
        """Largest ``r`` with ``|R(-x)| <= 1`` on all of ``[0, r]``.

        A linear mode ``exp(lambda t)`` with real ``lambda < 0`` stays bounded
        under a fixed step ``dt`` iff ``dt |lambda| <= r``: 2 for Euler and
        Heun, 2.785 for RK4, 3.307 for Dormand-Prince (``ode5``).
        """
        return float(self._first_growth(np.array([-1.0 + 0j]))[0])

    def step_limit(self, eigenvalues):
        """Largest fixed step (s) under which no decaying mode is amplified.

        Parameters
        ----------
        eigenvalues : array_like of complex
            Eigenvalues ``lambda`` (1/s) of a linearisation, any shape.

        Returns
        -------
        ndarray
            Same shape: for ``Re lambda < 0``, the largest ``dt`` with
            ``|R(s lambda)| <= 1`` for every ``s`` in ``(0, dt]``; ``inf`` for
            growing or neutral modes (``Re lambda >= 0``), which are the
            system's own and set no limit. Take the minimum over the
            eigenvalues of one linearisation.
        """
        lam = np.asarray(eigenvalues, dtype=complex)
        out = np.full(lam.shape, math.inf)
        decays = np.isfinite(lam) & (lam.real < 0)
        mod = np.abs(lam[decays])
        out[decays] = self._first_growth(lam[decays] / mod) / mod
        return out

    def _first_growth(self, directions, n_grid=200):
        """For unit complex ``directions``, the first ``r > 0`` with ``|R(r d)| > 1``.

        The stability region of an explicit s-stage method lies in the disk
        ``|z + s| <= s`` (Jeltsch and Nevanlinna), so a scan of ``|z| <= 2 s``
        finds every boundary; the crossing is then refined by bisection.
        """
        s = self.b.shape[0]
        r = np.linspace(0.0, 2.0 * s + 0.5, n_grid + 1)

        gamma = self.stability_polynomial[::-1]

        def grows(z):
            acc = np.zeros_like(z)
            for g in gamma:
                acc = acc * z + g
            return np.abs(acc) > 1.0 + 1e-12

        above = grows(directions[:, None] * r[None, 1:])
        found = above.any(axis=1)
        first = np.where(found, above.argmax(axis=1) + 1, n_grid)
        lo, hi = r[first - 1], r[first]
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            g = grows(directions * mid)
            hi = np.where(g, mid, hi)
            lo = np.where(g, lo, mid)
        return np.where(found, lo, r[-1])


_DP_A = np.array([
    [0, 0, 0, 0, 0, 0, 0],
    [1 / 5, 0, 0, 0, 0, 0, 0],
    [3 / 40, 9 / 40, 0, 0, 0, 0, 0],
    [44 / 45, -56 / 15, 32 / 9, 0, 0, 0, 0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0, 0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0, 0],
    [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0],
], dtype=float)[:6, :6].copy()   # contiguous, as every other tableau: one array type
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

DORMAND_PRINCE = ButcherTableau("dormand-prince-5(4)", _DP_A, _DP_B, _DP_C, order=5, e=_DP_E, P=_DP_P,
                                unroll=True)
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


# --- Rosenbrock (linearly implicit) methods ----------------------------------

@dataclass(frozen=True)
class RosenbrockTableau:
    """A stiffly accurate Rosenbrock method in the W-form of the kernels, checking itself.

    One step from ``(t, z)`` with ``W = I/(gamma h) - J`` solves, for ``i = 1..s``,
    ``W k_i = f(t + c_i h, z + sum_j a_ij k_j) + sum_j (C_ij / h) k_j + h d_i f_t``
    and takes ``z_new = z + sum_j a_sj k_j + k_s`` (the last stage point plus
    its correction); the last stage point itself is the embedded solution, so
    ``k_s`` is the error estimate (Hairer and Wanner, Sect. IV.7, eq. (7.25)).

    Parameters
    ----------
    name : str
    gamma : float
        The diagonal of the method's ``Gamma`` matrix.
    a, C : (s, s) arrays, strictly lower triangular (transformed ``alpha`` and ``Gamma``).
    c : (s,) array, stage nodes.
    d : (s,) array, weights of ``f_t`` (row sums of ``Gamma``).
    order, order_embedded : int
    H : (m, s) array, optional
        Dense output: ``D_l = sum_j H[l, j] k_j`` and, at ``t + theta h``,
        ``z(theta) = (1 - theta) z + theta (z_new + (1 - theta) (D_1 + theta (D_2
        + theta D_3)))`` (the form of OrdinaryDiffEq.jl). ``(0, s)``: the
        kernels interpolate with a cubic Hermite polynomial instead.

    Notes
    -----
    The check recovers the classical coefficients ``Gamma = (I/gamma - C)^-1``,
    ``alpha = a Gamma``, ``b = m Gamma`` (``m`` the weights of ``k`` above),
    ``beta = alpha + Gamma``, and requires ``c`` = row sums of ``alpha``,
    ``d`` = row sums of ``Gamma``, and, for every order ``q`` up to the
    declared one, the order conditions of the tall tree ``b^T beta^(q-1) 1 =
    1/q!`` (all linear problems) and of the bushy tree ``sum_i b_i c_i^(q-1)
    = 1/q`` (``q != 2``; at ``q = 2`` it is the tall one), and ``R(inf) = 1 -
    b^T beta^-1 1 = 0`` (L-stable main solution). These are necessary, not
    sufficient, conditions: ``tests/test_orders.py`` reads the order off the
    compiled kernel.
    """

    name: str
    gamma: float
    a: np.ndarray
    C: np.ndarray
    c: np.ndarray
    d: np.ndarray
    order: int
    order_embedded: int
    H: np.ndarray | None = None

    def __post_init__(self):
        s = self.c.shape[0]
        if self.a.shape != (s, s) or self.C.shape != (s, s) or self.d.shape != (s,):
            raise ValueError(f"{self.name}: inconsistent tableau shapes")
        if np.any(np.triu(self.a) != 0.0) or np.any(np.triu(self.C) != 0.0):
            raise ValueError(f"{self.name}: a and C must be strictly lower triangular")
        if self.H is None:
            object.__setattr__(self, "H", np.zeros((0, s)))
        if self.H.ndim != 2 or self.H.shape[1] != s or self.H.shape[0] not in (0, 3):
            raise ValueError(f"{self.name}: H must be (3, s) or (0, s)")
        gam, alpha = self.classical()
        tol = 1e-12
        if not np.allclose(alpha.sum(axis=1), self.c, rtol=0, atol=tol):
            raise ValueError(f"{self.name}: c must be the row sums of alpha")
        if not np.allclose(gam.sum(axis=1), self.d, rtol=0, atol=tol):
            raise ValueError(f"{self.name}: d must be the row sums of Gamma")
        beta = alpha + gam
        for label, m, p in (("main", self.weights(False), self.order),
                            ("embedded", self.weights(True), self.order_embedded)):
            b = m @ gam
            for q in range(1, p + 1):
                tall = b @ np.linalg.matrix_power(beta, q - 1) @ np.ones(s)
                fails = None
                if abs(tall - 1.0 / math.factorial(q)) > tol:
                    fails = "tall"
                elif q != 2 and abs(b @ self.c ** (q - 1) - 1.0 / q) > tol:
                    fails = "bushy"
                if fails:
                    raise ValueError(f"{self.name}: {label} solution fails the order-{q} "
                                     f"{fails} tree")
        if abs(1.0 - self.weights(False) @ gam @ np.linalg.solve(beta, np.ones(s))) > tol:
            raise ValueError(f"{self.name}: R(inf) must be 0 (L-stability)")
        for arr in (self.a, self.C, self.c, self.d, self.H):
            arr.setflags(write=False)

    def classical(self):
        """``(Gamma, alpha)`` of the classical form (Hairer and Wanner, eq. (7.4))."""
        s = self.c.shape[0]
        gam = np.linalg.inv(np.eye(s) / self.gamma - self.C)
        return gam, self.a @ gam

    def weights(self, embedded):
        """Weights ``m`` of the ``k_j`` in the main (or embedded) solution."""
        m = self.a[-1].copy()
        if not embedded:
            m[-1] = 1.0
        return m


_RODAS4_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1.544, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.9466785280815826, 0.2557011698983284, 0.0, 0.0, 0.0, 0.0],
    [3.314825187068521, 2.896124015972201, 0.9986419139977817, 0.0, 0.0, 0.0],
    [1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 0.0, 0.0],
    [1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 1.0, 0.0],
])
_RODAS4_C = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [-5.6688, 0.0, 0.0, 0.0, 0.0, 0.0],
    [-2.430093356833875, -0.2063599157091915, 0.0, 0.0, 0.0, 0.0],
    [-0.1073529058151375, -9.594562251023355, -20.47028614809616, 0.0, 0.0, 0.0],
    [7.496443313967647, -10.24680431464352, -33.99990352819905, 11.70890893206160, 0.0, 0.0],
    [8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136,
     -6.058818238834054, 0.0],
])
RODAS4 = RosenbrockTableau(
    "rodas4", 0.25, _RODAS4_A, _RODAS4_C,
    np.array([0.0, 0.386, 0.21, 0.63, 1.0, 1.0]),
    np.array([0.25, -0.1043, 0.1035, -0.3620000000000023e-01, 0.0, 0.0]),
    order=4, order_embedded=3)
"""Rodas4 (Hairer and Wanner, Solving ODEs II, Sect. IV.7, code RODAS): 6 stages,
order 4(3), L-stable, stiffly accurate; Hermite dense output in the kernels."""

_R5_A6 = [-14.09640773051259, 6.925207756232704, -41.47510893210728, 2.343771018586405,
          24.13215229196062]
_RODAS5_A = np.array([
    [0.0] * 8,
    [2.0] + [0.0] * 7,
    [3.040894194418781, 1.041747909077569] + [0.0] * 6,
    [2.576417536461461, 1.622083060776640, -0.9089668560264532] + [0.0] * 5,
    [2.760842080225597, 1.446624659844071, -0.3036980084553738, 0.2877498600325443] + [0.0] * 4,
    _R5_A6 + [0.0] * 3,
    _R5_A6 + [1.0, 0.0, 0.0],
    _R5_A6 + [1.0, 1.0, 0.0],
])
_RODAS5_C = np.array([
    [0.0] * 8,
    [-10.31323885133993] + [0.0] * 7,
    [-21.04823117650003, -7.234992135176716] + [0.0] * 6,
    [32.22751541853323, -4.943732386540191, 19.44922031041879] + [0.0] * 5,
    [-20.69865579590063, -8.816374604402768, 1.260436877740897, -0.7495647613787146] + [0.0] * 4,
    [-46.22004352711257, -17.49534862857472, -289.6389582892057, 93.60855400400906,
     318.3822534212147, 0.0, 0.0, 0.0],
    [34.20013733472935, -14.15535402717690, 57.82335640988400, 25.83362985412365,
     1.408950972071624, -6.551835421242162, 0.0, 0.0],
    [42.57076742291101, -13.80770672017997, 93.98938432427124, 18.77919633714503,
     -31.58359187223370, -6.685968952921985, -5.810979938412932, 0.0],
])
_RODAS5_H = np.array([
    [27.354592673333357, -6.925207756232857, 26.40037733258859, 0.5635230501052979,
     -4.699151156849391, -1.6008677469422725, -1.5306074446748028, -1.3929872940716344],
    [44.19024239501722, 1.3677947663381929e-13, 202.93261852171622, -35.5669339789154,
     -181.91095152160645, 3.4116351403665033, 2.5793540257308067, 2.2435122582734066],
    [-44.0988150021747, -5.755396159656812e-13, -181.26175034586677, 56.99302194811676,
     183.21182741427398, -7.480257918273637, -5.792426076169686, -5.32503859794143],
])
RODAS5 = RosenbrockTableau(
    "rodas5", 0.19, _RODAS5_A, _RODAS5_C,
    np.array([0.0, 0.38, 0.3878509998321533, 0.4839718937873840, 0.4570477008819580,
              1.0, 1.0, 1.0]),
    np.array([0.19, -0.1823079225333714636, -0.319231832186874912, 0.3449828624725343,
              -0.377417564392089818, 0.0, 0.0, 0.0]),
    order=5, order_embedded=4, H=_RODAS5_H)
"""Rodas5 (Di Marzo 1993; Hairer and Wanner, Solving ODEs II, Sect. VI.4): 8 stages,
order 5(4), L-stable, stiffly accurate, with a dense output of order 4 from the
stages (no extra evaluations). Coefficients and dense-output weights as in
OrdinaryDiffEq.jl, ``lib/OrdinaryDiffEqRosenbrock/src/rosenbrock_tableaus.jl``
(``Rodas5Tableau``), which cites G. Di Marzo, "Rodas5(4) -- Méthodes de
Rosenbrock d'ordre 5(4) adaptées aux problèmes différentiels-algébriques",
Master's thesis, University of Geneva, 1993."""

_RODAS5P_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [2.849394379747939, 0.45842242204463923, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [-6.954028509809101, 2.489845061869568, -10.358996098473584, 0.0, 0.0, 0.0, 0.0, 0.0],
    [2.8029986275628964, 0.5072464736228206, -0.3988312541770524, -0.04721187230404641, 0.0,
     0.0, 0.0, 0.0],
    [-7.502846399306121, 2.561846144803919, -11.627539656261098, -0.18268767659942256,
     0.030198172008377946, 0.0, 0.0, 0.0],
    [-7.502846399306121, 2.561846144803919, -11.627539656261098, -0.18268767659942256,
     0.030198172008377946, 1.0, 0.0, 0.0],
    [-7.502846399306121, 2.561846144803919, -11.627539656261098, -0.18268767659942256,
     0.030198172008377946, 1.0, 1.0, 0.0],
])
_RODAS5P_C = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [-14.155112264123755, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [-17.97296035885952, -2.859693295451294, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [147.12150275711716, -1.41221402718213, 71.68940251302358, 0.0, 0.0, 0.0, 0.0, 0.0],
    [165.43517024871676, -0.4592823456491126, 42.90938336958603, -5.961986721573306, 0.0, 0.0,
     0.0, 0.0],
    [24.854864614690072, -3.0009227002832186, 47.4931110020768, 5.5814197821558125,
     -0.6610691825249471, 0.0, 0.0, 0.0],
    [30.91273214028599, -3.1208243349937974, 77.79954646070892, 34.28646028294783,
     -19.097331116725623, -28.087943162872662, 0.0, 0.0],
    [37.80277123390563, -3.2571969029072276, 112.26918849496327, 66.9347231244047,
     -40.06618937091002, -54.66780262877968, -9.48861652309627, 0.0],
])
_RODAS5P_H = np.array([
    [25.948786856663858, -2.5579724845846235, 10.433815404888879, -2.3679251022685204,
     0.524948541321073, 1.1241088310450404, 0.4272876194431874, -0.17202221070155493],
    [-9.91568850695171, -0.9689944594115154, 3.0438037242978453, -24.495224566215796,
     20.176138334709044, 15.98066361424651, -6.789040303419874, -6.710236069923372],
    [11.419903575922262, 2.8879645146136994, 72.92137995996029, 80.12511834622643,
     -52.072871366152654, -59.78993625266729, -0.15582684282751913, 4.883087185713722],
])
_RODAS5P_NODES = np.array([0.0, 0.6358126895828704, 0.4095798393397535, 0.9769306725060716,
    0.4288403609558664, 1.0, 1.0, 1.0])
_RODAS5P_D = np.array([0.21193756319429014, -0.42387512638858027, -0.3384627126235924,
    1.8046452872882734, 2.325825639765069, 0.0, 0.0, 0.0])
RODAS5P = RosenbrockTableau("rodas5p", 0.21193756319429014, _RODAS5P_A, _RODAS5P_C,
                            _RODAS5P_NODES, _RODAS5P_D, order=5, order_embedded=4, H=_RODAS5P_H)
"""Rodas5P (Steinebach 2023): Rodas5's structure (8 stages, order 5(4), L-stable,
stiffly accurate, order-4 dense output) with coefficients chosen for a more
reliable embedded error estimate. On the paper's loop Rodas5's estimate
misses the initial transient by a factor 10-100 (4.5e-6 µm from the fine ode5
reference at rtol = atol = 1e-8, against 9.5e-8 µm for Rodas5P;
docs/performance.md), so ``solver="stiff"`` is Rodas5P. Coefficients as in
OrdinaryDiffEq.jl, ``lib/OrdinaryDiffEqRosenbrock/src/rosenbrock_tableaus.jl``
(``Rodas5PTableau``); G. Steinebach, "Construction of Rosenbrock-Wanner method
Rodas5P and numerical benchmarks within the Julia Differential Equations
package", BIT Numer. Math. 63, 27 (2023)."""

ROSENBROCK_SOLVERS = {"rodas5p": RODAS5P, "rodas5": RODAS5, "rodas4": RODAS4}
"""Rosenbrock methods of the ``stiff`` kernels by name (``stiff`` is ``rodas5p``)."""
