"""The published law as its authors coded it: eq. (8) with the sign of kappa_1 inverted.

Notation::

    h_d   = ((A - kappa_1) x_tilde + A x_d - x_d_dot + B d_p u) / B          coded (8)
    e_hat = h_hat - h_d
    u_dot = (-k_1 sgn(e_hat) sqrt|e_hat| - k_2 e_hat) / A_bw                 (12), (21)

The letter prints (8) with ``(A + kappa_1)``. The authors' Simulink model of
their companion MPC letter, which takes this virtual control from this letter
and cites it for the proof, computes it with ``(A - kappa)``: chart ``hd`` of
``PiezoMPC2_17.slx`` in github.com/gfloresc/MPC_Gen_Bouc-Wen,

    hd = (1/B)*( (A - kappa)*xtes + A*xd - xd_dot + B*dp*u );

with ``kappa = 500;`` at line 59 of ``piezo_main.m``. That letter prints it as
eq. (15), ``h_d = (1/B)([A - kappa_1] x_tilde + A x_d - x_d_dot + B d_p u)``.
The coded sign turns out to be the one that stabilises the loop for Table I
(``docs/corrected-law.md``, section 4).

The law runs on the printed law's kernel unit ``_kernels.published_law``:
:func:`params` puts ``-kappa_1`` into its ``kappa_1``, so
``published-as-coded`` with ``kappa_1 = k`` is ``published`` with
``kappa_1 = -k``, bit for bit.

References
----------
G. Flores, M. Rakotondrabe, "Robust nonlinear control for a piezoelectric
actuator in a robotic hand using only position measurements", IEEE Control
Syst. Lett. 6 (2022) 872-877.
G. Flores, N. Aldana, M. Rakotondrabe, "Model predictive control based on the
generalized Bouc-Wen model for piezoelectric actuators in robotic hand with
only position measurements", IEEE Control Syst. Lett. 6 (2022) 2186-2191,
doi:10.1109/LCSYS.2021.3136456; code at github.com/gfloresc/MPC_Gen_Bouc-Wen
(commit bf4de4c3cf53).
"""

from typing import NamedTuple

from .. import _kernels as K
from . import published
from ._law import Law


class PublishedAsCodedGains(NamedTuple):
    """Gains of the published law as coded; those of :class:`PublishedGains`.

    Parameters
    ----------
    k_1 : float
        Gain of the square-root term sgn(e) sqrt|e| of (12)/(21), e = h_hat - h_d, µm^0.5/s.
    k_2 : float
        Gain of the linear term in e = h_hat - h_d of (12)/(21), 1/s.
    kappa_1 : float
        Gain of the virtual control (8) in the coded sign, ``(A - kappa_1) x_tilde``, 1/s
        (the authors' ``kappa = 500``).
    theta : float
        Observer parameter of (3)-(4), 1/s.
    h_sat : float
        Saturation of h_hat seen by the laws (Remark 1), µm; 0 disables it.
    """

    k_1: float = 20.0
    k_2: float = 15.0
    kappa_1: float = 500.0
    theta: float = 100.0
    h_sat: float = 0.0


def printed_kappa_1(kappa_1):
    """The printed law's ``kappa_1`` (1/s) that gives the coded law with ``kappa_1``:
    ``A + (-kappa_1) = A - kappa_1``. The digital port uses it too."""
    return -kappa_1


def check(g):
    """The printed law's checks (fields as floats; theta > 0, h_sat >= 0)."""
    return PublishedAsCodedGains(*published.check(g))


def params(g):
    """The printed law's parameters of the loop record, with ``-kappa_1`` as its kappa_1."""
    return published.params(g._replace(kappa_1=printed_kappa_1(g.kappa_1)))


PUBLISHED_AS_CODED = Law(
    name="published-as-coded", law_id=K.LAW_PUBLISHED, gains=PublishedAsCodedGains,
    check=check, params=params, kernel=K.published_law,
    summary="the published law with (A - kappa_1) in (8), as its authors coded it")
