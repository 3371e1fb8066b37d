"""The one set of numba options of piezoloop's kernels, and ``sgn``.

A module of its own so that a block's leaf kernel module (``_bouc_wen_kernels``) can
take the options without importing ``_kernels``, which imports it: ``_kernels``
re-exports every name here, and the modules that take them from ``_kernels`` keep
doing so (docs/architecture.md, "Compilation").
"""

from numba import njit

JIT = dict(cache=True, nogil=True, forceinline=False)
# Two ways to inline, chosen per function (docs/performance.md, "Compile cost"):
# INLINE pastes a function's numba IR into each caller, where it is typed again
# at every call site; only the small scalar leaves and the thin per-stage glue
# use it. The assemblers and laws, large and called at every stage, are typed
# and compiled once as functions of scalars and tuples and carry LLVM's
# ``alwaysinline`` (ASSEMBLER, numba's ``forceinline``): LLVM pastes their
# optimised code into the stage loop, so the unrolled ode5 pays no call, while
# numba types them once. IR-inlining them made the cold compile of
# ``integrate_fixed`` 87 s against 6 s now, for the same bits and speed.
# ``forceinline`` is set explicitly everywhere: numba otherwise lets a callee
# inherit it from whichever caller compiled it first.
INLINE = dict(JIT, inline="always")
ASSEMBLER = dict(JIT, forceinline=True, error_model="numpy")
# A compiled function called with a literal int (``f(0)``, or a variable first
# assigned 0) is typed for ``Literal[int](0)``: one signature, and one compilation of
# the callee, per constant, beside the ``int64`` one a loop index gives. The drivers
# pass ``np.int64(k)`` where they mean a plain index (_kernels._rhs_row's row).


@njit(**INLINE)
def sgn(a):
    """Signum with sgn(0) = 0, as in eqs. (12) and (21)."""
    if a > 0.0:
        return 1.0
    if a < 0.0:
        return -1.0
    return 0.0


# Last step of the import: drop this module's cached kernels if its sources changed.
from . import _numba_cache  # noqa: E402
_numba_cache.drop_if_sources_changed(__file__)
