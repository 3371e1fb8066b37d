"""The Dahl-hysteresis stage of Flores and Rakotondrabe (2023): a second-order mechanical
stage whose hysteresis is a Dahl state driven by the velocity.

Notation (the authors' ``params.m`` and Simulink charts; ``x1`` in µm, ``x2`` in µm/s,
``u`` in V, ``t`` in s)::

    x1_dot = x2                                                       (Sigma_1)
    x2_dot = -(k_p/m_p) x1 - (c_p/m_p) x2 + (d_p/m_p) u + Delta
    z_dot  = -alpha x2 - beta |x2| z                                   (Dahl state)
    Delta  = -(gamma/m_p) sgn(x2) z - F(t)/m_p                         (unknown term)
    y      = x1

Shipped as MATLAB Function blocks of ``Simulations/DhalObserverController.slx``
(gfloresc/Dahl_control, commit da57d40): chart_53 ``System/System`` (the rates),
chart_118 (the same equations on the varied parameters), chart_191 (``Delta``, the
``pert`` function), chart_80 (the open-loop copy). The Dahl state is bounded by
``alpha/beta`` (from ``|z| < alpha/beta`` its rate points inward) and its rate does not
depend on ``u``: this is not a Hammerstein model (the other ``models.KINDS`` feed eq. (1b)
with a hysteresis of ``u``); the stage is its own plant block.

Two records, one set of equations: :class:`DahlStage` is the letter's record
(``piezoloop.letters.dahl``, states ``x1, x2, z``); :class:`Dahl` is the same stage as a
plant of ``pl.simulate`` (``models.KINDS["dahl"]``): ``x = x1`` is the loop's position,
its block holds ``x2, z``, and its compiled functions are :func:`dahl_plant` (the
continuous loop's rate, with ``delta_x`` added to ``x1_dot`` as in (1b) and ``delta_h`` to
``z_dot`` as in (1a); the external force ``F`` of ``Delta`` is 0) and :func:`dahl_advance`
(the sampled plant: RK4 substeps over the held voltage). Equations, derivations and the
measured accuracy: ``docs/models.md``, "Dahl".

The parameters' units are those of the supplement's Table I (m_p in g, c_p in N s/m,
d_p in N/V, k_p in N/m; gamma, alpha, beta without unit); the authors use the numbers as
they stand with x in µm, and so does this block: the equations above are what runs.

References
----------
G. Flores and M. Rakotondrabe, "Dahl hysteresis modeling and position control of
piezoelectric digital manipulator", *IEEE Control Syst. Lett.*, 2023 (README BibTeX of
github.com/gfloresc/Dahl_control; volume, pages and DOI not verified), and its
supplementary material (Table I, Table IV).
"""

from typing import NamedTuple

import numpy as np
from numba import njit

from .. import _digital_kernels as DK
from .. import _kernels as K
from .._digital_kernels import amp_lag
from .._kernels import INLINE, JIT, L_M0, L_X, sgn


class DahlStage(NamedTuple):
    """The stage's parameters, as the authors' ``params.m`` names them.

    Parameters
    ----------
    m_p : float
        Mass (the supplement says g).
    c_p : float
        Damping (N s/m in the supplement).
    d_p : float
        Piezoelectric force coefficient (N/V in the supplement).
    k_p : float
        Stiffness (N/m in the supplement).
    gamma : float
        Weight of the hysteresis force ``-(gamma/m_p) sgn(x2) z`` in ``Delta``.
    alpha : float
        Dahl gain: ``z_dot = -alpha x2 - beta |x2| z``.
    beta : float
        Dahl decay; ``|z| <= alpha/beta`` once there.
    """

    m_p: float
    c_p: float
    d_p: float
    k_p: float
    gamma: float
    alpha: float
    beta: float

    state_names = ("x1", "x2", "z")

    @property
    def d(self):
        """``d = d_p/m_p``, the input gain of x2 (``params.m`` line 16)."""
        return self.d_p / self.m_p

    @property
    def z_max(self):
        """``alpha/beta``: the bound of the Dahl state."""
        return self.alpha / self.beta

    def A_x(self):
        """``A_x = [[0, 1], [-k_p/m_p, -c_p/m_p]]`` (``params.m`` lines 7-8)."""
        return np.array([[0.0, 1.0], [-self.k_p / self.m_p, -self.c_p / self.m_p]])

    def varied(self):
        """The supplement's Table IV set, as ``params.m`` lines 19-27 compute it:
        ``m_p - 0.3 m_p``, ``k_p + 0.1 k_p``, ``c_p - 0.25 c_p``, ``d_p + 0.1 d_p``,
        ``alpha - 0.35 alpha``, ``beta + 0.4 beta``, ``gamma + 0.15 gamma``."""
        return DahlStage(m_p=self.m_p - 0.3 * self.m_p, c_p=self.c_p - 0.25 * self.c_p,
                         d_p=self.d_p + 0.1 * self.d_p, k_p=self.k_p + 0.1 * self.k_p,
                         gamma=self.gamma + 0.15 * self.gamma,
                         alpha=self.alpha - 0.35 * self.alpha,
                         beta=self.beta + 0.4 * self.beta)

    def rates(self, x1, x2, z, u, Delta):
        """``(x1_dot, x2_dot, z_dot)`` in NumPy (the readable twin of :func:`stage_rates`)."""
        x2 = np.asarray(x2, dtype=float)
        return (x2, -(self.k_p / self.m_p) * np.asarray(x1) - (self.c_p / self.m_p) * x2
                + self.d * np.asarray(u) + np.asarray(Delta),
                -self.alpha * x2 - self.beta * np.abs(x2) * np.asarray(z))


SCRIPT = DahlStage(m_p=0.1828, c_p=2.5973e3, d_p=0.0468, k_p=2.6065e4, gamma=0.01,
                   alpha=1.1773e6, beta=121.9874)
"""Table I, verbatim from ``Simulations/params.m``: ``mp, cp, dp, kp`` line 4,
``gamma`` line 5 (its comment: "0.1 or 0.01"), ``alpha`` line 13, ``beta`` line 14.
Line 65 later overwrites ``beta`` with 5000 (the SMC gain): see the letter module's
``beta_overwrite`` switch."""

INITIAL_STATE = (0.25, 1.0, 2.0)
"""``x(0) = [0.25; 1]`` (µm, µm/s) and ``z(0) = 2``: the Integrators 6, 2 (x) and 1, 3 (z)
of subsystem ``System`` [343], and 6, 1 of ``Open Loop system`` [818]."""


@njit(**JIT)
def dahl_rate(x2, z, alpha, beta):
    """Dahl state rate ``z_dot = -alpha x2 - beta |x2| z`` (chart_53, line 6)."""
    return -alpha * x2 - beta * abs(x2) * z


@njit(**JIT)
def unknown_term(p, x2, z, F):
    """``Delta = -(gamma/m_p) sgn(x2) z - F/m_p`` (chart_191 ``pert``; ``F`` in the
    authors' force unit, ``100 (dist + 1)`` there). ``sgn(0) = 0`` as MATLAB's ``sign``."""
    return -(p.gamma / p.m_p) * np.sign(x2) * z - F / p.m_p


@njit(**JIT)
def stage_rates(p, x1, x2, z, u, Delta):
    """``(x1_dot, x2_dot, z_dot)`` of the stage ``p`` under the voltage ``u`` (V) and the
    unknown term ``Delta`` (chart_53: ``x_ddot = A_x x + B_x (d u + Delta)``)."""
    # (1) Sigma_1: the mechanical stage, A_x of params.m lines 7-8, d of line 16
    x2_dot = -(p.k_p / p.m_p) * x1 - (p.c_p / p.m_p) * x2 + (p.d_p / p.m_p) * u + Delta
    # (2) the Dahl state, driven by the velocity
    return x2, x2_dot, dahl_rate(x2, z, p.alpha, p.beta)


# --- the stage as a plant block of pl.simulate (models.KINDS["dahl"]) ------------------

class Dahl(NamedTuple):
    """The Dahl stage as a plant of the continuous and the sampled loop.

    Parameters
    ----------
    m_p, c_p, d_p, k_p, gamma, alpha, beta : float
        As :class:`DahlStage` (the authors' ``params.m``; their numbers, used as they stand
        with x1 in µm, x2 in µm/s, u in V). ``m_p > 0``, ``k_p > 0``, ``c_p >= 0``,
        ``beta >= 0``.

    Notes
    -----
    The plant block (``x`` = x1, then ``x2``, ``z``)::

        x1_dot = x2 + delta_x
        x2_dot = -(k_p/m_p) x1 - (c_p/m_p) x2 + (d_p/m_p) u - (gamma/m_p) sgn(x2) z
        z_dot  = -alpha x2 - beta |x2| z + delta_h

    ``Result.h`` records ``z``; ``InitialConditions.x`` sets x1, ``.h`` sets z, and x2
    starts at 0. The lumped input the block returns is the static position of its force,
    ``v = (d_p u - gamma sgn(x2) z) / k_p`` (µm; x1 -> v at rest, as x -> d_p u - h in
    (1b)).
    """

    m_p: float
    c_p: float
    d_p: float
    k_p: float
    gamma: float
    alpha: float
    beta: float

    kind = "dahl"
    n_states = 2
    state_names = ("x2", "z")
    zoh_exact = False   # the sampled plant substeps its nonlinear ODE (digital.SUBSTEPS)

    @classmethod
    def script(cls):
        """The authors' Table I set (:data:`SCRIPT`) as a plant."""
        return cls(**SCRIPT._asdict())

    def stage(self):
        """The same parameters as the letter's :class:`DahlStage`."""
        return DahlStage(**self._asdict())

    def kernel_pack(self):
        """``[k_p/m_p, c_p/m_p, d_p/m_p, gamma/m_p, alpha, beta]``: the rates' constants."""
        m = self.m_p
        return np.array([self.k_p / m, self.c_p / m, self.d_p / m, self.gamma / m,
                         self.alpha, self.beta], dtype=float)

    def rate(self, x1, x2, z, u, delta_x=0.0, delta_h=0.0):
        """``(x1_dot, x2_dot, z_dot)`` of the block, NumPy (``DahlStage.rates`` with
        ``Delta`` of :func:`unknown_term` at F = 0, plus the two disturbances)."""
        x2 = np.asarray(x2, dtype=float)
        Delta = -(self.gamma / self.m_p) * np.sign(x2) * np.asarray(z, dtype=float)
        x1_dot, x2_dot, z_dot = self.stage().rates(x1, x2, z, u, Delta)
        return x1_dot + delta_x, x2_dot, z_dot + delta_h

    def branch_slopes(self, z, u=None):
        """Quasi-static dx1/du on the rising and falling branch at the Dahl state ``z``, µm/V.

        At rest ``k_p x1 = d_p u - gamma s z`` (s = sgn(x2)) and along a branch
        ``dz/dx1 = -alpha - beta s z``, so ``dx1/du = d_p / (k_p - gamma (s alpha + beta z))``
        (docs/models.md, "Dahl"); ``u`` is unused.
        """
        z = np.asarray(z, dtype=float)
        return tuple(self.d_p / (self.k_p - self.gamma * (s * self.alpha + self.beta * z))
                     for s in (1.0, -1.0))

    def boundedness(self):
        """Bounded for ``beta > 0``: ``|z| <= max(|z(0)|, alpha/beta)`` (its rate points
        inward beyond), so the force and, with ``c_p, k_p > 0``, the stage are bounded."""
        bounded = self.beta > 0.0
        return {"bounded": bounded, "h_bound": self.alpha / self.beta if bounded else None,
                "violations": [] if bounded else ["beta > 0"],
                "warning": None if bounded else "Dahl set with beta = 0: z is unbounded"}

    def initial_state(self, h0=0.0):
        """``(x2, z) = (0, h0)``: the stage at rest, the Dahl state at ``h0``."""
        return np.array([0.0, float(h0)])

    def check(self):
        """The model's own conditions (after ``models.validate``'s finiteness): a message
        or None."""
        for name, ok in (("m_p", self.m_p > 0.0), ("k_p", self.k_p > 0.0)):
            if not ok:
                return f"{name} must be > 0 (got {getattr(self, name)})"
        for name in ("c_p", "beta"):
            if not getattr(self, name) >= 0.0:
                return f"{name} must be >= 0 (got {getattr(self, name)})"
        return None

    def recorded_h(self, states, u, model):
        """``Result.h``: the Dahl state z (``states``: x2, z per record)."""
        return np.asarray(states)[:, 1]

    def sampled_part(self, initial, model, n_linear):
        """The sampled plant's part (``digital.plant_record``): the rates' constants as the
        record's own part (``mat[o_own:]``, ``DP_*``), ``(x2, z) = (0, initial.h)`` after
        the delay line of the state; ``h`` reports z.

        The stage is the model itself: the linear part is its bare position slot (no
        structural modes, creep or sensor filter; refused otherwise)."""
        if n_linear != 1:
            from ..params import PiezoloopError

            raise PiezoloopError("a Dahl plant is its own stage: the sampled loop runs it "
                                 "without modes, creep or a sensor bandwidth")
        return {}, self.kernel_pack(), float(initial.h), self.initial_state(initial.h)


# kernel pack slots of Dahl.kernel_pack()
DP_K, DP_C, DP_D, DP_G, DP_ALPHA, DP_BETA = 0, 1, 2, 3, 4, 5


@njit(**INLINE)
def _block_rates(k, c, d, g, alpha, beta, x1, x2, z, u, delta_x, delta_h):
    """``(x1_dot, x2_dot, z_dot)`` with the constants of the pack (``g = gamma/m_p``)."""
    # (1) Sigma_1 with Delta = -(gamma/m_p) sgn(x2) z (F = 0), delta_x as in (1b)
    x2_dot = -k * x1 - c * x2 + d * u - g * sgn(x2) * z
    # (2) the Dahl state, driven by the velocity, delta_h as in (1a)
    return x2 + delta_x, x2_dot, dahl_rate(x2, z, alpha, beta) + delta_h


@njit(**JIT)   # a call, not inlined: see the note above register_plant below
def dahl_plant(z, u, u_dot, delta_x, delta_h, pk, lay, dz):
    """The plant block's rates into ``dz`` (``x`` = x1, then x2, z); returns
    ``v = (d_p u - gamma sgn(x2) z) / k_p`` (µm). ``u_dot`` is unused: the Dahl state is
    driven by the stage's velocity, not the voltage's."""
    m0 = lay[L_M0]
    x2 = z[m0]
    zz = z[m0 + 1]
    k = pk[DP_K]
    g = pk[DP_G]
    dz[lay[L_X]], dz[m0], dz[m0 + 1] = _block_rates(
        k, pk[DP_C], pk[DP_D], g, pk[DP_ALPHA], pk[DP_BETA], z[lay[L_X]], x2, zz, u,
        delta_x, delta_h)
    return (pk[DP_D] * u - g * sgn(x2) * zz) / k


@njit(**JIT)
def dahl_advance(ps, pp, level, t0):
    """The sampled Dahl plant over one sample [t0, t0 + Ts) under the held ``level`` (V).

    Notes
    -----
    The block's ODE (no closed form: ``beta |x2| z`` is bilinear and ``sgn(x2)`` switches)
    by ``n_sub`` classical RK4 steps a sample; the voltage is the staircase ``level``
    from t0 on (no amplifier bandwidth) or the amplifier's output along the substep
    (:func:`~piezoloop._digital_kernels.amp_lag` at the substep's start, middle and end,
    exact). x1 sits in the linear part's (bare) position slot, x2 and z after the delay
    line; ``ps[PS_H]`` reports z.
    """
    # (0) unpack
    n = pp.n
    own = pp.mat
    o = pp.o_own
    k = own[o + DP_K]
    c = own[o + DP_C]
    d = own[o + DP_D]
    g = own[o + DP_G]
    alpha = own[o + DP_ALPHA]
    beta = own[o + DP_BETA]
    o_s = DK.PS_S + 2 * n + pp.delay
    wc = pp.amp.wc
    slew = pp.amp.slew
    n_sub = pp.n_sub
    h = pp.dts
    dxs = pp.delta_x
    x1 = ps[DK.PS_S]
    x2 = ps[o_s]
    zz = ps[o_s + 1]
    u_a = ps[DK.PS_U_A]
    # (1) ZOH amplifier: the output jumps to the level at t0
    if wc == 0.0:
        u_a = level
    u_m = u_a
    u_e = u_a
    for j in range(n_sub):
        ta = t0 + j * h
        # (2) with a bandwidth: the output along the substep
        if wc != 0.0:
            u_m = amp_lag(u_a, level, 0.5 * h, wc, slew)
            u_e = amp_lag(u_a, level, h, wc, slew)
        dx_a = DK.delta_x_at(dxs, ta)
        dx_m = DK.delta_x_at(dxs, ta + 0.5 * h)
        dx_e = DK.delta_x_at(dxs, ta + h)
        # (3) one RK4 step of the block's ODE
        a1, b1, c1 = _block_rates(k, c, d, g, alpha, beta, x1, x2, zz, u_a, dx_a, 0.0)
        a2, b2, c2 = _block_rates(k, c, d, g, alpha, beta, x1 + 0.5 * h * a1,
                                  x2 + 0.5 * h * b1, zz + 0.5 * h * c1, u_m, dx_m, 0.0)
        a3, b3, c3 = _block_rates(k, c, d, g, alpha, beta, x1 + 0.5 * h * a2,
                                  x2 + 0.5 * h * b2, zz + 0.5 * h * c2, u_m, dx_m, 0.0)
        a4, b4, c4 = _block_rates(k, c, d, g, alpha, beta, x1 + h * a3, x2 + h * b3,
                                  zz + h * c3, u_e, dx_e, 0.0)
        x1 += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        x2 += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        zz += h / 6.0 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
        u_a = u_e
    ps[DK.PS_S] = x1
    ps[o_s] = x2
    ps[o_s + 1] = zz
    ps[DK.PS_H] = zz
    ps[DK.PS_U_A] = u_a


# Both functions are ordinary compiled functions (JIT), called from the generated chains,
# not inlined into them as the Bouc-Wen and PI blocks are: every registered block sits in
# every general-path driver and in the sampled plant's step, run or not, and inlined the
# Dahl block added about 10 s of CPU to a cold compile of runs that never use it
# (docs/models.md, "Dahl"); as a call it costs one call per stage of a Dahl run.
K.register_plant(Dahl, dahl_plant, dahl_advance)


# Last step of the import: drop this module's cached kernels if its sources changed.
from .. import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
