"""The plain-C baseline of target 2: ``benchmarks/c/corrected_ode5.c`` through ctypes.

The C file is the corrected closed loop (plant (1a)-(1b), observer (3)-(4),
corrected law with the dither (C7)) and a fixed-step Dormand-Prince loop,
written independently of piezoloop's kernels. :func:`build` compiles it with
``cc -O2`` into a temporary directory at benchmark time; :func:`run_ode5`
calls it in this process (same allocator, same interpreter overhead around
the call as ``simulate``), and returns the loop's own ``clock_gettime`` time
too. Units: µm, V, s.
"""

import ctypes
import math
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).resolve().parent / "c" / "corrected_ode5.c"
_DP = ctypes.POINTER(ctypes.c_double)


def build(cc=None, flags=("-O2",)):
    """Compile the C loop into a temporary directory; returns the ctypes function."""
    cc = cc or shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise RuntimeError("no C compiler (cc) on PATH")
    tmp = Path(tempfile.mkdtemp(prefix="piezoloop-c-"))
    lib = tmp / "corrected_ode5.so"
    try:
        subprocess.run([cc, *flags, "-shared", "-fPIC", "-o", str(lib), str(SOURCE), "-lm"],
                       check=True)
        f = ctypes.CDLL(str(lib)).run_ode5
    finally:
        shutil.rmtree(tmp, ignore_errors=True)   # loaded: the file is not needed (POSIX)
    f.restype = ctypes.c_long
    f.argtypes = [_DP, _DP, ctypes.c_double, ctypes.c_long, ctypes.c_double, _DP, _DP, _DP, _DP]
    return f


def parameters(scenario):
    """The C parameter vector (``enum`` of the C file) from a corrected-law scenario."""
    if scenario.controller != "corrected" or not scenario.fast:
        raise ValueError("the C baseline is the corrected law on a Bouc-Wen plant and one sine")
    from piezoloop.laws import LAWS
    # what the loop record (``_kernels.loop_record``) is built from: the C file forms
    # the derived constants itself, with the same expressions
    g = LAWS[scenario.controller].params(scenario.law_gains)
    r = scenario.reference
    return np.array([*scenario.plant, *scenario.model, g.kappa_1, g.theta, g.kappa_I,
                     g.lambda_, g.b_min, g.h_sat, g.dither_amp, g.dither_freq, g.b_warn,
                     r.amplitude, r.frequency, r.offset, r.phase, *scenario.disturbance],
                    dtype=float)


def run_ode5(f, scenario, t_end=10.0, dt=1e-4, bound=1e12):
    """Run the C loop; returns (t, z, outputs, loop seconds). Outputs: x_d, u, u_dot, h_d."""
    p = parameters(scenario)
    z0 = np.ascontiguousarray(scenario.initial.to_state(), dtype=float)
    n_steps = int(round(t_end / dt))
    rec_t = np.empty(n_steps + 1)
    rec_z = np.empty((n_steps + 1, 6))
    rec_o = np.empty((n_steps + 1, 4))
    sec = ctypes.c_double(math.nan)
    ptr = lambda a: a.ctypes.data_as(_DP)  # noqa: E731
    n = f(ptr(p), ptr(z0), dt, n_steps, bound, ptr(rec_t), ptr(rec_z), ptr(rec_o),
          ctypes.byref(sec))
    return rec_t[:n], rec_z[:n], rec_o[:n], sec.value
