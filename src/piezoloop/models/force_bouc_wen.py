"""Force output of a piezoelectric actuator pressing a deformable object (classical Bouc-Wen).

Notation (units mN, µm, V, s)::

    f      contact force (mN), the measured output       h      Bouc-Wen state (µm)
    u      voltage (V)                                   Delta  lumped disturbance (mN/s)
    alpha_1, alpha_2   actuator dynamics (1, s)          d_p    piezo coefficient (µm/V)
    p      actuator compliance (µm/mN)                   k_ob, c_ob  object stiffness (mN/µm)
                                                                     and damping (mN s/µm)

The actuator of compliance ``p`` presses a Kelvin-Voigt object ``(k_ob, c_ob)``::

    (alpha_2 + p c_ob) f_dot + (alpha_1 + p k_ob) f = (k_ob + c_ob s)(d_p u - h)      (F1)
    h_dot = A_bw u_dot - B_bw |u_dot| h - G_bw u_dot |h|                              (1a)

which the authors' script divides through by ``e_2 = alpha_2 + p c_ob``::

    f_dot = -a_1 f - a_5 h + a_2 u_dot + a_3 u - a_4 h_dot + Delta                   (F2)
    a_1 = e_1/e_2, a_2 = d_p c_ob/e_2, a_3 = d_p k_ob/e_2, a_4 = c_ob/e_2, a_5 = k_ob/e_2,
    e_1 = alpha_1 + p k_ob

(1a) is piezoloop's classical Bouc-Wen rate, reused as it is
(``_bouc_wen_kernels.bouc_wen_rate``); (F2) is new. ``h_dot`` in (F2) is an input of
:func:`force_rate`: the shipped model feeds it the previous step's clipped value
(a Simulink Memory block), the letter the current one; the loop decides
(``letters/force_barrier.py``).

References
----------
G. Flores and M. Rakotondrabe, "Classical Bouc-Wen hysteresis modeling and force control
of a piezoelectric robotic hand manipulating deformable object", IEEE Control Systems
Letters, 2023 (README BibTeX of github.com/gfloresc/Force_Barrier_Bouc-Wen; DOI not
verified). Parameters: ``Simulations/ObsStatesPlusPertParameters.m`` (blob 59e332b7,
commit 4428e79a), lines 2-15 (set 1), 18-63 (sets 2-4, commented out), 66-77 (a_1..a_5).
Chart ``System/System`` (chart_72) of ``ObserverStatesPlusPert.slx`` holds (F2) and (1a).
"""

from typing import NamedTuple

import numpy as np
from numba import njit

from .. import _numba_cache
from .._bouc_wen_kernels import bouc_wen_rate
from .._kernels import ASSEMBLER


class ForceCoefficients(NamedTuple):
    """The kernel form of :class:`ForceBoucWen`: the script's ``a_1 .. a_5`` (lines 73-77)
    and the Bouc-Wen parameters, formed once with the script's expressions."""

    a_1: float
    a_2: float
    a_3: float
    a_4: float
    a_5: float
    A_bw: float
    B_bw: float
    G_bw: float


class ForceBoucWen(NamedTuple):
    """Force plant (F1)-(1a): an actuator with classical Bouc-Wen hysteresis on an object.

    Parameters
    ----------
    alpha_1 : float
        Actuator dynamics' static coefficient (dimensionless; the script's ``alfa1``).
    alpha_2 : float
        Actuator time constant, s (``alfa2``).
    d_p : float
        Piezoelectric coefficient, µm/V.
    p : float
        Actuator compliance, µm/mN.
    k_ob : float
        Object stiffness, mN/µm.
    c_ob : float
        Object damping, mN s/µm.
    A_bw, B_bw, G_bw : float
        Bouc-Wen (1a): µm/V, 1/V, 1/V.

    Defaults are the script's "ORIGINAL SET" (``ObsStatesPlusPertParameters.m`` lines 2-15).
    """

    alpha_1: float = 1.0          # line 2
    alpha_2: float = 0.001        # line 3
    d_p: float = 1.0773           # line 5
    p: float = 1.3                # line 6
    k_ob: float = 1.0 / 3.738     # line 9
    c_ob: float = 1.0             # line 10
    A_bw: float = 0.40648         # line 13
    B_bw: float = 0.40648         # line 14 ("ESTE LO CAMBIE": from 0.00833, for B > |G|)
    G_bw: float = 0.00833         # line 15

    kind = "force-bouc-wen"
    state_names = ("f", "h")

    def coefficients(self):
        """:class:`ForceCoefficients`, with the script's lines 66-77 letter for letter."""
        e1 = self.alpha_1 + self.p * self.k_ob
        e2 = self.alpha_2 + self.p * self.c_ob
        f1 = self.d_p * self.k_ob
        f2 = self.d_p * self.c_ob
        g1 = self.k_ob
        g2 = self.c_ob
        return ForceCoefficients(a_1=e1 / e2, a_2=f2 / e2, a_3=f1 / e2, a_4=g2 / e2,
                                 a_5=g1 / e2, A_bw=self.A_bw, B_bw=self.B_bw, G_bw=self.G_bw)

    def static_force(self, u, h):
        """The equilibrium force of (F1) at constant ``u`` (V) and ``h`` (µm), mN."""
        return self.k_ob * (self.d_p * np.asarray(u, float) - np.asarray(h, float)) \
            / (self.alpha_1 + self.p * self.k_ob)


PARAMETER_SETS = {
    1: ForceBoucWen(),
    2: ForceBoucWen(d_p=1.11, p=1.8, k_ob=1.0 / 1.5, A_bw=0.11, B_bw=0.0084, G_bw=0.0084),
    3: ForceBoucWen(d_p=0.98, p=1.5, k_ob=1.0 / 2.0, A_bw=0.108, B_bw=0.0079, G_bw=0.0079),
    4: ForceBoucWen(A_bw=0.10648, B_bw=0.00843, G_bw=0.00833),
}
"""The script's four sets (lines 2-15 active; 18-31, 34-47, 50-63 commented out)."""

TABLE_I_DIFFERENCES = {2: {"B_bw": 0.00841, "G_bw": 0.0084}, 3: {"G_bw": 0.0078}}
"""Where the supplement's Table I (CBW_Force.pdf, blob 36ca4776) prints another value than
the script (docs/letters-models.md 3.5, B7)."""


@njit(**ASSEMBLER)
def force_rate(c, f, h, u, u_dot, h_dot, Delta):
    """f_dot of (F2), mN/s: ``c`` a :class:`ForceCoefficients`, ``h_dot`` (µm/s) as the loop
    feeds it, ``Delta`` (mN/s) the disturbance.

    Grouped as the chart computes it: ``Gamma z + g_ + [1; 0] Delta``.
    """
    return (-c.a_1 * f - c.a_5 * h) + (c.a_2 * u_dot + c.a_3 * u - c.a_4 * h_dot) + Delta


@njit(**ASSEMBLER)
def hysteresis_rate(c, h, u_dot):
    """h_dot of (1a), µm/s: piezoloop's Bouc-Wen rate on ``c``'s parameters."""
    return bouc_wen_rate(h, u_dot, c.A_bw, c.B_bw, c.G_bw)


_numba_cache.drop_if_sources_changed(__file__)
