"""piezoloop._c_translate: the kernels' Python source as C99, checked by compiling it.

Small functions in the translated subset (tuple returns through pointers, integer
counters, Python's floor division, chained comparisons, numba's min/max) are translated,
compiled with ``cc`` and compared with Python on the same inputs, bit for bit; what is
outside the subset is refused. The kernels' own translation is checked end to end by
tests/test_export_c.py (every command of the exported controllers).
"""

import ctypes
import math
import shutil
import subprocess

import numpy as np
import pytest

from piezoloop import _digital_kernels as DK
from piezoloop._c_translate import TranslationError, translate

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")

SCALE = 2.5


def _poly(x, n):
    """A Horner sum and a count, returned as a tuple (two pointer outputs in C)."""
    acc = 0.0
    count = 0
    for i in range(n):
        acc = acc * x + SCALE * i      # left to right: (acc * x) + (SCALE * i)
        count += 1
    return acc, count * 1.0


def _mix(a, b, k):
    """Floor division of integers, a chained comparison, min/max, a conditional."""
    q = k // 3
    inside = 0.0 <= a <= b
    m = min(max(a, -b), b)
    s, _ = _poly(a, q)
    return (s - m - a / b if inside else m) + (1.0 if (a > b) & (k > 2) else 0.0)


def _table(pack, o, t):
    """Reads an array at an offset."""
    n = int(pack[o])
    v = 0.0
    for i in range(n):
        v += pack[o + 1 + i] * math.floor(t * (i + 1))
    return v


PRELUDE = """
#include <math.h>
#include <stdint.h>
typedef double real;
#define PL_C(x) (x)
#define PL_FABS fabs
#define PL_SQRT sqrt
#define PL_EXPM1 expm1
#define PL_LOG log
#define PL_SIN sin
#define PL_COS cos
#define PL_EXP exp
#define PL_INLINE static inline
static real pl_min(real a, real b) { return (b < a) ? b : a; }
static real pl_max(real a, real b) { return (b > a) ? b : a; }
static real pl_floor(real x) { int64_t i = (int64_t)x; if ((real)i > x) i -= 1; return (real)i; }
static int64_t pl_floordiv(int64_t a, int64_t b)
{ int64_t q = a / b; return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q; }
"""
API = """
double mix(double a, double b, long k) { return pl_mix(a, b, k); }
double table(const double *pack, long o, double t) { return pl_table(pack, o, t); }
"""


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    d = tmp_path_factory.mktemp("translate")
    (d / "t.c").write_text(PRELUDE + translate([_poly, _mix, _table]) + API)
    subprocess.run(["cc", "-O2", "-std=c99", "-ffp-contract=off", "-Wall", "-Wextra",
                    "-Werror", "-fPIC", "-shared", "-o", str(d / "t.so"), str(d / "t.c"),
                    "-lm"], check=True, capture_output=True)
    lib = ctypes.CDLL(str(d / "t.so"))
    lib.mix.restype = ctypes.c_double
    lib.mix.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.c_long]
    lib.table.restype = ctypes.c_double
    lib.table.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_double]
    return lib


def test_translated_functions_compute_pythons_bits(lib):
    rng = np.random.default_rng(3)
    for a, b, k in zip(rng.normal(0, 3, 300), rng.uniform(0.1, 5, 300),
                       rng.integers(-7, 30, 300)):
        want = _mix(float(a), float(b), int(k))
        got = lib.mix(float(a), float(b), int(k))
        assert np.float64(got).view(np.int64) == np.float64(want).view(np.int64), (a, b, k)


def test_translated_array_reads_with_an_offset(lib):
    pack = np.array([9.0, 9.0, 3.0, 0.5, -1.25, 2.0])
    for t in (0.0, 0.3, -1.7, 12.9):
        assert lib.table(pack.ctypes.data, 2, t) == _table(pack, 2, t)


def test_the_kernels_translate_with_their_comments():
    from piezoloop._kernels import sgn

    text = translate([sgn, DK._bw_segment, DK.bw_jump])
    assert "/* (2) inside one region the solution is monotone" in text
    assert "PL_INLINE real pl_bw_jump(real h, real du, real A_bw, real B_bw, real G_bw)" in text


def _power(x):
    return x ** 2


def _listy(x):
    return [x for _ in range(2)][0]


def _keyword(x):
    return round(x, ndigits=2)


@pytest.mark.parametrize("func", [_power, _listy, _keyword])
def test_what_is_outside_the_subset_is_refused(func):
    with pytest.raises(TranslationError, match=func.__name__):
        translate([func])


def _swap(a, b):
    """A tuple assignment whose values read its targets: through temporaries."""
    a, b = b, a - b
    return a * 10.0 + b


def test_a_tuple_assignment_reading_its_targets_is_simultaneous(tmp_path):
    text = PRELUDE + translate([_swap]) + "double swap(double a, double b) " \
        "{ return pl_swap(a, b); }\n"
    (tmp_path / "s.c").write_text(text)
    subprocess.run(["cc", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror",
                    "-Wno-unused-function", "-fPIC", "-shared", "-o", str(tmp_path / "s.so"), str(tmp_path / "s.c"), "-lm"], check=True,
                   capture_output=True)
    lib = ctypes.CDLL(str(tmp_path / "s.so"))
    lib.swap.restype = ctypes.c_double
    lib.swap.argtypes = [ctypes.c_double, ctypes.c_double]
    assert lib.swap(3.0, 1.0) == _swap(3.0, 1.0) == 12.0
