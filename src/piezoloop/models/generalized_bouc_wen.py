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
from typing import NamedTuple

import numpy as np
from numba import njit

from .. import _kernels as K
from .._kernels import ASSEMBLER, L_M0, L_X, PK_D_P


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

    def check(self):
        """The model's own conditions (after ``models.validate``'s finiteness): a message
        or None."""
        if not self.tau > 0.0:
            return f"tau must be > 0 (got {self.tau})"
        if not self.n_bw > 0.0:
            return f"n_bw must be > 0 (got {self.n_bw})"
        return None


@njit(**ASSEMBLER)
def generalized_bouc_wen_plant(z, u, u_dot, delta_x, delta_h, pk, lay, dz):
    """(G1) and (1b) of the state ``z`` into ``dz``; returns ``v = d_p u - h`` (µm)."""
    m0 = lay[L_M0]
    h = z[m0]
    # (1) eq. (G1), with delta_h
    dz[m0] = K.generalized_bouc_wen_rate(h, u, u_dot, pk) + delta_h
    # (2) eq. (1b) on the lumped input v
    v = pk[PK_D_P] * u - h
    dz[lay[L_X]] = K.stage_1b(z[lay[L_X]], v, delta_x, pk)
    return v


# no sampled plant yet: the sampled-data loop refuses this model (digital.true_plant)
K.register_plant(GeneralizedBoucWen, generalized_bouc_wen_plant)

# Last step of the import: drop this module's cached kernels if its sources changed.
from .. import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
