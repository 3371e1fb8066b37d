"""The corrected law (docs/corrected-law.md): PI tracking on the lumped input
v = d_p u - h, an inner loop on the observer's v_hat, and the dither (C7).

Notation (``docs/notation.md``)::

    B v_d   = x_d_dot - A y - kappa_1 x_tilde - kappa_I xi,   xi_dot = x_tilde = y - x_d
    r       = v_d_dot + (theta^2 / B)(x_hat - y) - lambda (v_hat - v_d)
    u_dot   = r / max(b_hat, b_min) + w(h_hat) U_d f_d wave(f_d t)               (C7)

The kernel unit is ``_kernels.corrected_law``: it returns u_dot, h_d and the
exact gradient of u_dot, from which the stiff solver's Jacobian is assembled
(``_kernels._jacobian_corrected``).
"""

from typing import NamedTuple

from .. import _kernels as K
from ._law import Law, check_h_sat, check_theta, floats, nonnegative, positive


class CorrectedGains(NamedTuple):
    """Gains of the corrected law.

    Parameters
    ----------
    kappa_1 : float
        Proportional gain of the outer loop on x_tilde = y - x_d, 1/s.
    theta : float
        Observer parameter of (3)-(4), 1/s.
    kappa_I : float
        Integral gain of the corrected outer loop, 1/s^2.
    lambda_ : float
        Rate of the corrected inner loop, 1/s.
    b_min : float
        Floor on the estimated input gain dv/du of the corrected law, µm/V.
    h_sat : float
        Saturation of h_hat seen by the laws (Remark 1), µm; 0 disables it.
    dither_V : float
        Amplitude of the corrected law's dither (C7), V; 0 disables it. It acts
        only where the other branch's slope falls below ``b_warn``.
    dither_hz : float
        Frequency of the corrected law's dither, Hz.
    b_warn : float
        Slope of the other branch (µm/V) below which the dither starts.
    """

    kappa_1: float = 500.0
    theta: float = 100.0
    kappa_I: float = 62500.0
    lambda_: float = 5000.0
    b_min: float = 1e-2
    h_sat: float = 0.0
    dither_V: float = 0.05
    dither_hz: float = 500.0
    b_warn: float = 0.1


def check(g):
    """Fields as floats; theta, kappa_1, lambda, b_min > 0; kappa_I, h_sat and the
    dither's >= 0."""
    vals = floats(g)
    check_theta(vals)
    nonnegative(vals, "dither_V", "dither_hz", "b_warn")
    check_h_sat(vals)
    positive(vals, "b_min", why=": it is the divisor floor of the corrected law")
    positive(vals, "kappa_1", "lambda_")
    nonnegative(vals, "kappa_I")
    return CorrectedGains(**vals)


def params(g):
    """The corrected law's parameters of the loop record (``_kernels.LawParams``)."""
    return K.LawParams(kappa_1=g.kappa_1, theta=g.theta, kappa_I=g.kappa_I, lambda_=g.lambda_,
                       b_min=g.b_min, h_sat=g.h_sat, dither_amp=g.dither_V,
                       dither_freq=g.dither_hz, b_warn=g.b_warn)


CORRECTED = Law(name="corrected", law_id=K.LAW_CORRECTED, gains=CorrectedGains, check=check,
                params=params, kernel=K.corrected_law,
                summary="PI tracking of v = d_p u - h with an inner loop on v_hat "
                        "(docs/corrected-law.md)")
