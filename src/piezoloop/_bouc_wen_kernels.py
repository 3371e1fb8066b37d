"""The Bouc-Wen block's leaf equation, (1a), and its partial derivatives.

    h_dot = A_bw u_dot - B_bw |u_dot| h - G_bw u_dot |h|        (1a)

(Flores & Rakotondrabe, IEEE L-CSS 2021; units µm, V, s.) The model's record and its
plant block are in ``models/bouc_wen.py``; this leaf sits in a kernel module of its own
because every loop calls it -- the paper's specialisation of ``_kernels._rhs_row``, the
observer (4), the exact Jacobian, the sampled plant and the hand -- and ``_kernels``
cannot import ``models/`` (whose modules import ``_kernels`` and ``_digital_kernels``:
an import circle). It imports only ``_jit``; an edit here recompiles the kernel modules
whose import closure holds it, and nothing else (``_numba_cache``).
"""

from ._jit import INLINE, sgn
from numba import njit


@njit(**INLINE)
def bouc_wen_partials(h, u_dot, A_bw, B_bw, G_bw):
    """(1a) without disturbance and its partial derivatives.

    Returns ``(h_dot, dh_dot/dh, dh_dot/du_dot)`` in µm/s, 1/s and µm/V.
    ``sgn(h)`` and ``sgn(u_dot)`` are held at their values (one-sided
    derivatives at the kinks |h| = 0, |u_dot| = 0). Callers that use only
    ``h_dot`` pay nothing for the partials: after inlining they are dead
    float arithmetic, which LLVM deletes.
    """
    return (A_bw * u_dot - B_bw * abs(u_dot) * h - G_bw * u_dot * abs(h),
            -B_bw * abs(u_dot) - G_bw * u_dot * sgn(h),
            A_bw - B_bw * sgn(u_dot) * h - G_bw * abs(h))


@njit(**INLINE)
def bouc_wen_rate(h, u_dot, A_bw, B_bw, G_bw):
    """Right-hand side of (1a) without disturbance, in µm/s (:func:`bouc_wen_partials`)."""
    return bouc_wen_partials(h, u_dot, A_bw, B_bw, G_bw)[0]


# Last step of the import: drop this module's cached kernels if its sources changed.
from . import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
