"""The published law, eqs. (8), (12), (21) of Flores & Rakotondrabe (2021).

Notation::

    h_d   = ((A + kappa_1) x_tilde + A x_d - x_d_dot + B d_p u) / B          (8)
    e_hat = h_hat - h_d
    u_dot = (-k_1 sgn(e_hat) sqrt|e_hat| - k_2 e_hat) / A_bw                 (12), (21)

The kernel unit is ``_kernels.published_law``.
"""

from typing import NamedTuple

from .. import _kernels as K
from ._law import Law, check_h_sat, check_theta, floats


class PublishedGains(NamedTuple):
    """Gains of the published law.

    Parameters
    ----------
    k_1 : float
        Gain of the square-root term sgn(e) sqrt|e| of (12)/(21), e = h_hat - h_d, µm^0.5/s.
    k_2 : float
        Gain of the linear term in e = h_hat - h_d of (12)/(21), 1/s.
    kappa_1 : float
        Gain of the virtual control (8), 1/s.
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


def check(g):
    """Fields as floats; theta > 0, h_sat >= 0."""
    vals = floats(g)
    check_theta(vals)
    check_h_sat(vals)
    return PublishedGains(**vals)


def params(g):
    """The published law's parameters of the loop record (``_kernels.LawParams``)."""
    return K.LawParams(k_1=g.k_1, k_2=g.k_2, kappa_1=g.kappa_1, theta=g.theta, h_sat=g.h_sat)


PUBLISHED = Law(name="published", law_id=K.LAW_PUBLISHED, gains=PublishedGains, check=check,
                params=params, kernel=K.published_law,
                summary="virtual control (8) and the output-feedback law (21), as printed")
