"""The continuous loop's fixed-step driver as the ``kernel`` fixture's two variants.

``_kernels.integrate_fixed`` is the cached wrapper of the generic ``solvers.fixed``; its own
``.py_func`` would compile the driver again, uncached. The Python variant is the generic
driver's ``.py_func`` (its loop in Python, calling the registered compiled equations), under
``integrate_fixed``'s signature.
"""
from piezoloop import _kernels as K
from piezoloop import solvers as S


def _fixed_py(z0, t0, dt, n_steps, every, a, b, c, P, law, bound, rec_t, rec_z, rec_o, z_end,
              step0):
    return S.fixed.py_func(P, z0, t0, dt, n_steps, every, law, a, b, c, bound, rec_t, rec_z,
                           rec_o, z_end, step0)


def integrate_fixed(kernel):
    """``K.integrate_fixed`` for the compiled variant of ``kernel``, else its Python twin."""
    return K.integrate_fixed if kernel(K.integrate_fixed) is K.integrate_fixed else _fixed_py
