"""The asymmetric generalized Bouc-Wen model (G1) of ``docs/models.md``.

    h_dot = u_dot (A_bw - |h|^n psi(u, u_dot, h))                               (G1)
    psi   = B_bw sgn(u_dot h) + G_bw + beta_2 sgn(u u_dot) + beta_3 sgn(u h)
            + beta_4 sgn(u_dot) + beta_5 sgn(h) + beta_6 sgn(u)
    x_dot = A x + B (d_p u - h)                                                 (1b)

With ``G_bw = 0`` this is, letter for letter, eq. (1) of the authors'
follow-up letter (Flores, Aldana and Rakotondrabe 2022):
``h_dot = u_dot (alpha - |h|^m Phi(u, u_dot, h)) + delta_h``,
``Phi = beta_1 sgn(u_dot h) + beta_2 sgn(u_dot u) + beta_3 sgn(u h)
+ beta_4 sgn(u_dot) + beta_5 sgn(h) + beta_6 sgn(u)``, with alpha -> A_bw,
beta_1 -> B_bw, m -> n_bw; :meth:`GeneralizedBoucWen.published` is their
Section V set. ``G_bw`` (the classical gamma, a constant in psi) is kept so
that eq. (1a) of the first paper with ``G_bw != 0`` (Table I sets 1, 3, 4) is
a member: with ``beta_2 = ... = beta_6 = 0`` and ``n_bw = 1`` (G1) is (1a),
and the kernel gives the bits of the Bouc-Wen kernel (``tests/test_models.py``).
Its plant block: :func:`generalized_bouc_wen_plant` (the continuous loop's rate) and
:func:`gbw_advance` (the sampled plant: (G1) in u across each voltage step by
:func:`gbw_jump`, then (1b)'s exact ZOH; docs/models.md, "The sampled plant").
Units: d_p, A_bw in µm/V; B_bw, G_bw, beta_i in 1/V for n = 1 (1/(V µm^(n-1))
otherwise); tau in s.

References
----------
G. Flores, N. Aldana and M. Rakotondrabe, "Model predictive control based on
the generalized Bouc-Wen model for piezoelectric actuators in robotic hand
with only position measurements", *IEEE Control Syst. Lett.* 6, 2186-2191,
2022, doi:10.1109/LCSYS.2021.3136456, eq. (1) and Section V.
D. Habineza, M. Rakotondrabe and Y. Le Gorrec, "Multivariable generalized
Bouc-Wen modeling, identification and feedforward control and its application
to multi-DoF piezoelectric actuators", *IFAC Proc. Vol.* 47(3), 10952-10958,
2014 (their [7], the source of the betas and of m = 1).
J. Song and A. Der Kiureghian, "Generalized Bouc-Wen model for highly
asymmetric hysteresis", *J. Eng. Mech.* 132(6), 610-618, 2006.
"""

import itertools
import math
from typing import NamedTuple

import numpy as np
from numba import njit

from .. import _digital_kernels as DK
from .. import _kernels as K
from .._digital_kernels import _bw_segment
from .._kernels import (ASSEMBLER, INLINE, JIT, L_M0, L_X, PK_A_BW, PK_B_BW, PK_BETA_2,
                        PK_BETA_3, PK_BETA_4, PK_BETA_5, PK_BETA_6, PK_D_P, PK_G_BW, PK_N_BW,
                        sgn)


PUBLISHED_BETAS = {"B_bw": 0.0032, "beta_2": 0.0035, "beta_3": -0.0010, "beta_4": -0.0003,
                   "beta_5": -0.0002, "beta_6": 0.0004}
"""beta_1 (as ``B_bw``) .. beta_6 (1/V) of Flores, Aldana and Rakotondrabe (2022), Section V."""


class GeneralizedBoucWen(NamedTuple):
    """Generalized Bouc-Wen hysteresis (G1) feeding (1b).

    Parameters
    ----------
    d_p : float
        Piezoelectric coefficient (µm/V).
    A_bw : float
        Hysteresis amplitude (µm/V).
    B_bw : float
        psi's ``sgn(u_dot h)`` weight: B_bw of (1a), beta_1 of the 2022 letter's (1).
    G_bw : float
        psi's constant: G_bw of (1a); 0 (the default) in the 2022 letter's (1).
    beta_2, beta_3, beta_4, beta_5, beta_6 : float
        Asymmetric shape terms of psi: weights of ``sgn(u u_dot)``,
        ``sgn(u h)``, ``sgn(u_dot)``, ``sgn(h)``, ``sgn(u)``.
    n_bw : float
        Exponent of |h| (> 0); 1 is the paper's model.
    tau : float
        Time constant of (1b), s.
    """

    d_p: float
    A_bw: float
    B_bw: float
    G_bw: float = 0.0
    beta_2: float = 0.0
    beta_3: float = 0.0
    beta_4: float = 0.0
    beta_5: float = 0.0
    beta_6: float = 0.0
    n_bw: float = 1.0
    tau: float = 1e-3

    kind = "generalized-bouc-wen"
    n_states = 1
    state_names = ("h",)

    @classmethod
    def published(cls, d_p=1.6, A_bw=0.9, tau=1e-3):
        """The generalized model of Flores, Aldana and Rakotondrabe (2022), Section V.

        Their betas (:data:`PUBLISHED_BETAS`, from Habineza et al. 2014), m = 1,
        no ``G_bw``; ``d_p`` (µm/V) and ``A_bw`` (their alpha, µm/V) default to
        the values of the simulation script the authors published with the
        letter (``piezo_main.m``: alpha = 0.9, d_p = 1.6; its comment lists
        (1.0773, 0.40648) and (10, 0.4297) as the other sets, Table I's
        d_p and A_bw of sets 1 and 3 of the first paper).
        """
        return cls(d_p=d_p, A_bw=A_bw, G_bw=0.0, n_bw=1.0, tau=tau, **PUBLISHED_BETAS)

    @classmethod
    def from_bouc_wen(cls, p, **betas):
        """The generalized model that is the Bouc-Wen set ``p`` (plus ``betas``)."""
        return cls(d_p=p.d_p, A_bw=p.A_bw, B_bw=p.B_bw, G_bw=p.G_bw, tau=p.tau, **betas)

    def kernel_pack(self):
        """``[A, B, d_p, A_bw, B_bw, G_bw, beta_2..beta_6, n_bw]`` (PK_* layout)."""
        return np.array([-1.0 / self.tau, 1.0 / self.tau, self.d_p, self.A_bw, self.B_bw,
                         self.G_bw, self.beta_2, self.beta_3, self.beta_4, self.beta_5,
                         self.beta_6, self.n_bw], dtype=float)

    def psi(self, u, u_dot, h):
        """The shape function psi of (G1) (1/V^n), NumPy."""
        u, u_dot, h = (np.asarray(a, dtype=float) for a in (u, u_dot, h))
        return (self.B_bw * np.sign(u_dot * h) + self.G_bw + self.beta_2 * np.sign(u * u_dot)
                + self.beta_3 * np.sign(u * h) + self.beta_4 * np.sign(u_dot)
                + self.beta_5 * np.sign(h) + self.beta_6 * np.sign(u))

    def rate(self, h, u, u_dot):
        """h_dot of (G1), µm/s, NumPy."""
        h, u_dot = np.asarray(h, dtype=float), np.asarray(u_dot, dtype=float)
        return u_dot * (self.A_bw - np.abs(h) ** self.n_bw * self.psi(u, u_dot, h))

    def branch_slopes(self, h, u):
        """dv/du of v = d_p u - h on the rising and falling branch at (u, h), µm/V."""
        h, u = np.asarray(h, dtype=float), np.asarray(u, dtype=float)
        hn = np.abs(h) ** self.n_bw
        return tuple(self.d_p - (self.A_bw - hn * self.psi(u, s, h)) for s in (1.0, -1.0))

    def boundedness(self):
        """Whether |h| stays bounded for every bounded input (a sufficient condition).

        Bounded when A_bw > 0, psi > 0 wherever h grows away from 0 (u_dot h > 0:
        the slope A_bw - |h|^n psi falls to 0 at ``|h| = (A_bw/psi)^(1/n)``) and
        psi <= 0 wherever it shrinks (the slope stays >= A_bw > 0), for every
        sign of u. For betas at 0 these are Ikhouane and Rodellar's
        A_bw > 0, B_bw + G_bw > 0, B_bw - G_bw >= 0 (``params.boundedness_class``).

        Where the condition fails it can fail for real: if, for one sign of u
        and of h, psi on the branch that leaves 0 (psi_out) is below psi on
        the branch that returns (psi_back), dh/du = A_bw - |h| psi (n = 1) is
        linear in h on each branch and a cycle of u of travel 2a in that
        quadrant maps h affinely with slope ``exp((psi_back - psi_out) 2a)`` > 1:
        h grows without bound under a bounded input. The published set
        (:meth:`published`) has psi_out = -0.0002 < psi_back = 0.0010 1/V for
        u < 0, h > 0 (``docs/models.md``).
        """
        violations = []
        if not self.A_bw > 0.0:
            violations.append("A_bw > 0")
        loading = []
        for s_u, s_ud in itertools.product((1.0, -1.0), repeat=2):
            out = float(self.psi(s_u, s_ud, s_ud))      # h of the sign of u_dot
            back = float(self.psi(s_u, s_ud, -s_ud))
            loading.append(out)
            if not out > 0.0:
                violations.append(f"psi > 0 for sgn(u) = {s_u:+.0f}, sgn(u_dot) = {s_ud:+.0f}, "
                                  "u_dot h > 0")
            if not back <= 0.0:
                violations.append(f"psi <= 0 for sgn(u) = {s_u:+.0f}, sgn(u_dot) = {s_ud:+.0f}, "
                                  "u_dot h < 0")
        bounded = not violations and self.n_bw > 0
        h_bound = (self.A_bw / min(loading)) ** (1.0 / self.n_bw) if bounded else None
        warning = None if bounded else ("generalized Bouc-Wen set outside the bounded class "
                                        "(fails " + ", ".join(violations) + ")")
        return {"bounded": bounded, "h_bound": h_bound, "violations": violations,
                "warning": warning}

    def initial_state(self, h0=0.0):
        return np.array([float(h0)])

    def sampled_part(self, initial, model, n_linear):
        """The sampled plant's part (``digital.plant_record``): ``(fields, own, h,
        ps_extra)``: d_p, A_bw, B_bw, G_bw in the Bouc-Wen block's fields of the record,
        ``beta_2..beta_6, n_bw`` its own part (``mat[o_own:]``, ``GP_*``), h(0); no states
        of its own (h is ``ps[PS_H]``, as the Bouc-Wen block's)."""
        return ({"d_p": self.d_p, "A_bw": self.A_bw, "B_bw": self.B_bw, "G_bw": self.G_bw},
                np.array([self.beta_2, self.beta_3, self.beta_4, self.beta_5, self.beta_6,
                          self.n_bw], dtype=float), float(initial.h), np.zeros(0))

    def check(self):
        """The model's own conditions (after ``models.validate``'s finiteness): a message
        or None."""
        if not self.tau > 0.0:
            return f"tau must be > 0 (got {self.tau})"
        if not self.n_bw > 0.0:
            return f"n_bw must be > 0 (got {self.n_bw})"
        return None


@njit(**ASSEMBLER)
def generalized_bouc_wen_rate(h, u, u_dot, pk):
    """h_dot of the generalized Bouc-Wen model (G1) of ``docs/models.md``, µm/s.

    ``h_dot = u_dot (A_bw - |h|^n psi)`` with
    ``psi = B_bw sgn(u_dot h) + G_bw + beta_2 sgn(u u_dot) + beta_3 sgn(u h)
    + beta_4 sgn(u_dot) + beta_5 sgn(h) + beta_6 sgn(u)``. For ``n = 1`` the
    first three terms are evaluated term for term as (1a), so the betas at 0
    give the bits of :func:`~piezoloop._bouc_wen_kernels.bouc_wen_rate` (the added term is exactly 0).
    """
    A_bw = pk[PK_A_BW]
    B_bw = pk[PK_B_BW]
    G_bw = pk[PK_G_BW]
    n_bw = pk[PK_N_BW]
    extra = (pk[PK_BETA_2] * sgn(u * u_dot) + pk[PK_BETA_3] * sgn(u * h)
             + pk[PK_BETA_4] * sgn(u_dot) + pk[PK_BETA_5] * sgn(h) + pk[PK_BETA_6] * sgn(u))
    if n_bw == 1.0:
        return A_bw * u_dot - B_bw * abs(u_dot) * h - G_bw * u_dot * abs(h) - u_dot * abs(h) * extra
    h_n = abs(h) ** n_bw
    return A_bw * u_dot - B_bw * abs(u_dot) * sgn(h) * h_n - G_bw * u_dot * h_n - u_dot * h_n * extra


@njit(**ASSEMBLER)
def generalized_bouc_wen_plant(z, u, u_dot, delta_x, delta_h, pk, lay, dz):
    """(G1) and (1b) of the state ``z`` into ``dz``; returns ``v = d_p u - h`` (µm)."""
    m0 = lay[L_M0]
    h = z[m0]
    # (1) eq. (G1), with delta_h
    dz[m0] = generalized_bouc_wen_rate(h, u, u_dot, pk) + delta_h
    # (2) eq. (1b) on the lumped input v
    v = pk[PK_D_P] * u - h
    dz[lay[L_X]] = K.stage_1b(z[lay[L_X]], v, delta_x, pk)
    return v


# --- the sampled plant (docs/models.md, "Generalized Bouc-Wen", "The sampled plant") -------

# slots of GeneralizedBoucWen.sampled_part's own part (the record's ``mat[o_own:]``)
GP_BETA_2, GP_BETA_3, GP_BETA_4, GP_BETA_5, GP_BETA_6, GP_N_BW = 0, 1, 2, 3, 4, 5

JUMP_STEP_COUPLING = 0.005
"""n != 1: the RK4 steps of :func:`gbw_jump` in u are at most ``0.005 / L`` (V) long, L =
n |psi| |h|^(n-1) the local Lipschitz constant of dh/du in h, so where |h|^n is smooth each
step's local error is about (L drho)^5 / 120 = 3e-14 of h. A sample's move (0.06 V at
100 V, 1 Hz, Ts = 1e-4 s) is one step; the error of whole moves against solve_ivp:
``tests/test_gbw_sampled.py`` and docs/models.md."""
JUMP_STEP_MAX = 1.0
"""n != 1: and at most 1 V."""
JUMP_NEAR_ZERO = 0.0625
"""n != 1: and at most |h| / (16 |dh/du|): near h = 0 the steps shrink with |h| (|h|^n is
not smooth at 0), geometrically towards it and away from it."""
JUMP_STEP_MIN = 1e-9
"""n != 1: but at least 1e-9 V (the step that reaches h = 0 from |h| ~ 1e-9 |A_bw| µm)."""
JUMP_H_FLOOR = 1e-9
"""n < 1: |h| (µm) below which L is taken at this floor (L is infinite at h = 0)."""
JUMP_MAX_STEPS = 100000
"""n != 1: a bound on the RK4 steps of one jump (a safety net; a sample's jump takes one)."""


@njit(**JIT)
def _psi_rest(s, su, sigma, b2, b3, b4, b5, b6):
    """psi's beta terms on a piece of constant sgn(u_dot) = s, sgn(u) = su, sgn(h) = sigma."""
    return b2 * s * su + b3 * su * sigma + b4 * s + b5 * sigma + b6 * su


@njit(**JIT)
def _rk4_in_u(h, a, sp, n_bw, d):
    """One classical RK4 step of length ``d`` (V) of dh/drho = a - sp |h|^n (sp = s psi)."""
    k1 = a - sp * abs(h) ** n_bw
    k2 = a - sp * abs(h + 0.5 * d * k1) ** n_bw
    k3 = a - sp * abs(h + 0.5 * d * k2) ** n_bw
    k4 = a - sp * abs(h + d * k3) ** n_bw
    return h + d / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@njit(**JIT)
def _piece_rk4(h, a, sp, sigma, n_bw, rho):
    """h after a length ``rho`` (V) of dh/drho = a - sp |h|^n, in RK4 steps, or, where h
    reaches 0 on the way, ``(0, the length at which it does)``: ``(h, length covered)``.

    The piece's psi (``sp``, with the sgn(h) = sigma of its start) is continued through
    h = 0, where the right-hand side is continuous, so a step that crosses 0 is a smooth
    step; the crossing's length is then found by bisection on that step's length
    (60 halvings: to the rounding of the length)."""
    done = 0.0
    for _ in range(JUMP_MAX_STEPS):
        if done >= rho:
            break
        ah = abs(h)
        lip = n_bw * abs(sp) * max(ah, JUMP_H_FLOOR) ** (n_bw - 1.0)
        d = JUMP_STEP_COUPLING / lip if lip > 0.0 else JUMP_STEP_MAX
        # near h = 0, |h|^n is not smooth (its derivatives of order > n blow up): steps
        # of at most JUMP_NEAR_ZERO |h| / |h'|, geometric towards and away from 0
        slope = abs(a - sp * ah ** n_bw)
        if slope * d > JUMP_NEAR_ZERO * ah:
            d = JUMP_NEAR_ZERO * ah / slope
        d = min(max(d, JUMP_STEP_MIN), JUMP_STEP_MAX, rho - done)
        h_new = _rk4_in_u(h, a, sp, n_bw, d)
        if h != 0.0 and h_new * sigma <= 0.0:
            lo, hi = 0.0, d
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if _rk4_in_u(h, a, sp, n_bw, mid) * sigma > 0.0:
                    lo = mid
                else:
                    hi = mid
            return 0.0, done + hi
        h = h_new
        done += d
    return h, rho


@njit(**JIT)
def gbw_jump(h, u0, u1, A_bw, B_bw, G_bw, b2, b3, b4, b5, b6, n_bw):
    """Generalized Bouc-Wen state after the voltage moves monotonically from ``u0`` to
    ``u1`` (V): (G1) integrated in u.

    Parameters
    ----------
    h : float
        Hysteresis state before the move, µm.
    u0, u1 : float
        Voltage before and after, V (psi's sgn(u) terms need the levels, not only the step).
    A_bw, B_bw, G_bw, b2, b3, b4, b5, b6, n_bw : float
        The (G1) parameters (``GeneralizedBoucWen``'s fields; b_i = beta_i).

    Returns
    -------
    float
        h after the move, µm.

    Notes
    -----
    (G1) is rate independent: with ``rho = s (u - u0)``, ``s = sgn(u1 - u0)``,
    ``dh/drho = s A_bw - s |h|^n psi``. psi is constant on each piece of constant
    ``sgn(u)`` (su) and ``sgn(h)`` (sigma): the move is cut where u passes 0 (only where
    beta_2, beta_3 or beta_6 is not 0: otherwise psi does not see sgn(u)) and where h does.
    On a piece, for n = 1, ``|h| = sigma h`` and the ODE is linear,
    ``dh/drho = a - k h`` with ``a = s A_bw``, ``k = s sigma psi =
    B_bw + s sigma G_bw + s sigma (beta terms)``: :func:`bw_jump`'s closed form
    (``_bw_segment``) and its crossing of h = 0; with the betas at 0 this is bw_jump's
    arithmetic, operation for operation (the added term is an exact 0: its bits). For
    n != 1 a piece is integrated by RK4 in rho (:func:`_piece_rk4`, steps of at most
    :data:`JUMP_STEP_COUPLING` / L). From h = 0 the flow leaves 0 with the sign of a, so
    h crosses 0 at most once per piece of u: at most four pieces.
    """
    du = u1 - u0
    if du == 0.0:
        return h
    s = 1.0 if du > 0.0 else -1.0
    rem = abs(du)
    a = s * A_bw
    split_u = b2 != 0.0 or b3 != 0.0 or b6 != 0.0
    u = u0
    for _ in range(8):
        # (1) the piece: sgn(u) along it (from u = 0 the move's), where it ends in u
        su = sgn(u)
        if su == 0.0:
            su = s
        rho = rem
        if split_u and su != s and abs(u) < rem:
            rho = abs(u)
        # (2) sgn(h) along it; at h = 0 the flow decides (dh/drho = a there)
        sigma = sgn(h)
        if sigma == 0.0:
            sigma = sgn(a)
        rest = _psi_rest(s, su, sigma, b2, b3, b4, b5, b6)
        if n_bw == 1.0:
            # (3a) n = 1: linear on the piece, bw_jump's closed form
            k = B_bw + s * sigma * G_bw + s * sigma * rest
            h_end = _bw_segment(h, a, k, rho)
            if h == 0.0 or h_end * sigma > 0.0:
                h_new, covered = h_end, rho
            else:
                if k == 0.0:
                    rho_0 = -h / a
                else:
                    h_eq = a / k
                    rho_0 = -math.log(-h_eq / (h - h_eq)) / k
                h_new, covered = 0.0, min(rho_0, rho)
        else:
            # (3b) n != 1: RK4 in u on the piece, stopping where h reaches 0
            psi = B_bw * s * sigma + G_bw + rest
            h_new, covered = _piece_rk4(h, a, s * psi, sigma, n_bw, rho)
        h = h_new
        if covered >= rem:
            return h
        # (4) the rest of the move from the piece's end (u = 0 exactly where it ends there)
        #     (a piece that stops short of its length stopped at h = 0; one that ran its
        #     length short of the move's stopped at u = 0)
        u = u + s * covered if covered < rho else 0.0
        rem = rem - covered
    return h


@njit(**INLINE)
def _gbw_level_jump(h, u0, u1, pp):
    """(G1) across the monotone move ``u0 -> u1`` (:func:`gbw_jump`) with the plant
    record's parameters: the ``jump`` of :func:`~piezoloop._digital_kernels.advance_along`."""
    b = pp.mat
    o = pp.o_own
    return gbw_jump(h, u0, u1, pp.A_bw, pp.B_bw, pp.G_bw, b[o + GP_BETA_2], b[o + GP_BETA_3],
                    b[o + GP_BETA_4], b[o + GP_BETA_5], b[o + GP_BETA_6], b[o + GP_N_BW])


@njit(**JIT)   # a call, not inlined: Dahl's note below register_plant (models/dahl.py)
def gbw_advance(ps, pp, level, t0):
    """The sampled generalized Bouc-Wen plant over one sample [t0, t0 + Ts) under ``level``.

    Notes
    -----
    The Bouc-Wen plant's sample (:func:`~piezoloop._digital_kernels.advance_along`: the
    amplifier, its substeps, ``delta_h`` and the exact ZOH of the linear part) with
    :func:`gbw_jump` moving h across each voltage move: without amplifier bandwidth the
    output jumps to ``level`` at t0 and (G1) moves h across the step (exactly for n = 1);
    then u is held, so h moves only by ``delta_h``; with a bandwidth h jumps along
    :func:`~piezoloop._digital_kernels.amp_lag` to each substep's middle and end.
    """
    DK.advance_along(_gbw_level_jump, ps, pp, level, t0)


K.register_plant(GeneralizedBoucWen, generalized_bouc_wen_plant, gbw_advance)
# Last step of the import: drop this module's cached kernels if its sources changed.
from .. import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
