"""The one set of numba options of piezoloop's kernels, and ``sgn``.

A module of its own so that a block's leaf kernel module (``_bouc_wen_kernels``) can
take the options without importing ``_kernels``, which imports it: ``_kernels``
re-exports every name here, and the modules that take them from ``_kernels`` keep
doing so (docs/architecture.md, "Compilation").
"""

import os

from numba import njit, types
from numba.core import config as _numba_config
from numba.extending import intrinsic, overload
from numba.core.registry import cpu_target as _cpu_target

# LLVM's CPU model for piezoloop's kernels (docs/performance.md, "The CPU model LLVM tunes
# for"). numba compiles for the host's name (``znver1``, ``znver3``, ...) by default, which
# selects both the instruction set and LLVM's scheduling model for that core. On an AMD
# Zen 1 host (EPYC 7001, LLVM's ``znver1``) that scheduling model made the unrolled ode5
# loop 2.27x a plain C loop of the same equations, against 1.22x under LLVM's ``generic``
# model with the same host instruction set (numba keeps the host's features when only the
# name is set: AVX2, FMA, ...); the stiff run and the compile cost did not move beyond the
# machine's spread, the sampled loop was 1.06x and ``Controller.step``'s compiled loop
# 1.04-1.28x slower, and the records are the same bits (no contraction to FMA either way).
# The continuous loop's 1.8x decided it: piezoloop asks numba for the ``generic`` model
# unless told otherwise:
#   - ``NUMBA_CPU_NAME`` set by the user wins (numba reads it itself);
#   - ``PIEZOLOOP_NUMBA_CPU=host`` keeps numba's default, any other value is the model's name;
#   - if numba's CPU target was built before this import (another library decorated a
#     function first: numba builds it at the first decoration),
#     its machine is fixed for the process and nothing is changed: setting the name then
#     would stamp cache files with a model their code was not compiled for.
# numba re-reads its environment at every compilation (``config.reload_config``), so the
# name is set in ``os.environ``, where it also reaches child processes.
CPU_MODEL_DEFAULT = "generic"


def _choose_cpu_model(environ=os.environ, built=None):
    """Set ``NUMBA_CPU_NAME`` for piezoloop's kernels; return the model, or None (the host's)."""
    if "NUMBA_CPU_NAME" in environ:
        return environ["NUMBA_CPU_NAME"]
    wanted = environ.get("PIEZOLOOP_NUMBA_CPU", CPU_MODEL_DEFAULT)
    if built is None:
        built = "_toplevel_target_context" in vars(_cpu_target)
    if wanted == "host" or built:
        return None
    environ["NUMBA_CPU_NAME"] = wanted
    _numba_config.reload_config()
    return wanted


CPU_MODEL = _choose_cpu_model()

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
# LEAF: a helper called at several sites of the sample steps and plant advances, compiled
# once and pasted by LLVM (``alwaysinline``), with the Python error model of its callers
# (INLINE's IR inlining types it again at every site: ``model_jump`` at five sites made
# ``_controller_step``'s cold compile 15.8 s against 5.3 s, docs/performance.md).
LEAF = dict(JIT, forceinline=True)
# A compiled function called with a literal int (``f(0)``, or a variable first
# assigned 0) is typed for ``Literal[int](0)``: one signature, and one compilation of
# the callee, per constant, beside the ``int64`` one a loop index gives. The drivers
# pass ``np.int64(k)`` where they mean a plain index (_kernels._rhs_row's row).


def borrowed(arr):
    """A view of the C-contiguous array ``arr`` without its reference count: the same
    data, shape and type, with no owner (a NULL meminfo). In Python (a kernel's
    ``py_func``, ``NUMBA_DISABLE_JIT``) it is ``arr`` itself.

    numba increments and decrements an array's reference count around the uses of it by
    a called function, and its pruning pass removes such a pair only where the two sit in
    one basic block or a simple diamond (numba issues #2345 and #2350). In a loop over
    samples whose callees branch (the controller's step, the plant's advance) the pairs
    stay: each is a locked read-modify-write of the count (14 of them added 36 ns, 1.3x, to
    a 116 ns chain of arithmetic here: ``benchmarks/refcount_cost.py``). On a view with no
    owner numba's increment and decrement are a test of a null pointer and a branch.
    The caller must keep ``arr`` itself alive for as long as the view is used (a driver's
    argument is held by its caller for the whole call) and never return or store the
    view.
    """
    return arr


@intrinsic
def _borrowed(typingctx, arr):
    if not (isinstance(arr, types.Array) and arr.layout == "C"):
        return None

    def codegen(context, builder, signature, args):
        src = context.make_array(arr)(context, builder, value=args[0])
        out = context.make_array(arr)(context, builder)
        context.populate_array(out, data=src.data, shape=src.shape, strides=src.strides,
                               itemsize=src.itemsize, meminfo=None)
        return out._getvalue()

    return arr(arr), codegen


@overload(borrowed, jit_options=dict(cache=False, forceinline=True))
def _borrowed_overload(arr):
    if isinstance(arr, types.Array) and arr.layout == "C":
        return lambda arr: _borrowed(arr)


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
