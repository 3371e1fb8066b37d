"""The classical Bouc-Wen model of the paper, eq. (1a).

    h_dot = A_bw u_dot - B_bw |u_dot| h - G_bw u_dot |h|        (1a)
    x_dot = A x + B (d_p u - h),  A = -1/tau, B = 1/tau          (1b)

:class:`BoucWen` *is* :class:`piezoloop.params.PlantParams` (the same class:
Table I, validation and identification keep working on it). Its plant block is
:func:`bouc_wen_plant` (on the leaf ``_bouc_wen_kernels.bouc_wen_rate``, which the fast
path, the observer, the sampled plant and the hand share), its sampled plant ``_digital_kernels._plant_advance``
(exact across each voltage step, ``bw_jump``); its NumPy reference ``tests/reference.py``.
"""

from numba import njit

from .. import _digital_kernels as DK
from .. import _kernels as K
from .._bouc_wen_kernels import bouc_wen_rate
from .._kernels import ASSEMBLER, L_M0, L_X, PK_A_BW, PK_B_BW, PK_D_P, PK_G_BW
from ..params import PlantParams as BoucWen
from ..params import TABLE_I, boundedness_class

__all__ = ["BoucWen", "TABLE_I", "boundedness_class", "bouc_wen_plant"]


@njit(**ASSEMBLER)
def bouc_wen_plant(z, u, u_dot, delta_x, delta_h, pk, lay, dz):
    """(1a) and (1b) of the state ``z`` into ``dz``; returns ``v = d_p u - h`` (µm)."""
    m0 = lay[L_M0]
    h = z[m0]
    # (1) eq. (1a), with delta_h
    dz[m0] = bouc_wen_rate(h, u_dot, pk[PK_A_BW], pk[PK_B_BW], pk[PK_G_BW]) + delta_h
    # (2) eq. (1b) on the lumped input v
    v = pk[PK_D_P] * u - h
    dz[lay[L_X]] = K.stage_1b(z[lay[L_X]], v, delta_x, pk)
    return v


K.register_plant(BoucWen, bouc_wen_plant, DK._plant_advance)

# Last step of the import: drop this module's cached kernels if its sources changed.
from .. import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
