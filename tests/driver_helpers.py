"""The continuous loop's fixed-step driver as the ``kernel`` fixture's two variants.

``_kernels.integrate_fixed`` is the cached wrapper of the generic ``solvers.fixed``; its own
``.py_func`` would compile the driver again, uncached. The Python variant is the generic
driver's ``.py_func`` (its loop in Python, calling the registered compiled equations), under
``integrate_fixed``'s signature. The same for the stiff driver (``solvers.rosenbrock``
under ``integrate_stiff``'s; ``integrate_stiff`` binds the compiled ``integrate_rosenbrock``
to Rodas5P in Python).
"""
import math

import numpy as np

from piezoloop import _kernels as K
from piezoloop import solvers as S


def _fixed_py(z0, t0, dt, n_steps, every, a, b, c, P, law, bound, rec_t, rec_z, rec_o, z_end,
              step0):
    return S.fixed.py_func(P, z0, t0, dt, n_steps, every, law, a, b, c, bound, rec_t, rec_z,
                           rec_o, z_end, step0)


def integrate_fixed(kernel):
    """``K.integrate_fixed`` for the compiled variant of ``kernel``, else its Python twin."""
    return K.integrate_fixed if kernel(K.integrate_fixed) is K.integrate_fixed else _fixed_py


def _stiff_py(z0, t0, t_end, dt_record, n_grid, rtol, atol, dt_first, dt_max, max_steps, P,
              law, bound, metrics_from, rec_t, rec_z, rec_o, z_end, counters, metrics):
    """``K.integrate_stiff`` (Rodas5P) with the generic driver's Python body."""
    tab = (K.RODAS5P_GAMMA, K.RODAS5P_A, K.RODAS5P_CC, K.RODAS5P_C, K.RODAS5P_D, K.RODAS5P_H,
           K.RODAS5P_ORDER_ERR)
    w = K._ref_w(P.ref)
    sink = (math.cos(w * dt_record), math.sin(w * dt_record), metrics_from, rec_t, rec_z, rec_o)
    n, status, t, acc = S.rosenbrock.py_func(
        P, z0, t0, t_end, dt_record, n_grid, law, tab, rtol, atol, dt_first, dt_max, max_steps,
        bound, np.empty(0), sink, (0.0, 0.0, np.int64(0), 0.0, 0.0), z_end, counters)
    metrics[:] = acc
    return n, status, t


def integrate_stiff(kernel):
    """``K.integrate_stiff`` for the compiled variant of ``kernel``, else its Python twin."""
    compiled = kernel(K.integrate_rosenbrock) is K.integrate_rosenbrock
    return K.integrate_stiff if compiled else _stiff_py
