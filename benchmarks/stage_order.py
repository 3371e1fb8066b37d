"""The generic fixed-step driver's two stage orders, on the results that hang on them.

``solvers.fixed`` forms a stage as ``z + dt (sum_j a_sj K_j)`` for a record registered with
``scale_after_sum=True`` (the continuous loop's ``Loop``, the order of its driver before
issue 16) and as ``z + sum_j (dt a_sj) K_j`` otherwise (the letters', the order of
``solvers.rk_fixed`` before). This script registers a twin of each record class (same
fields, same compiled equations) with the other order and runs both through the same
driver:

* Section V's 16 closed loops (``tests/data/make_section_v.py``: ode5 at 1e-4 s to 10 s):
  max |y - y_own| (µm) and, where the run stops, the status and the time reached;
* the finite-time letter as shipped and its F5 run (``observer_x_sign=-1``): the letter's
  rms(x_hat - x) after 1 s (µm) and max |x - x_own| (µm) over 15 s.

No timing: these are the figures of docs/architecture.md, "Records and the generic solvers".

Run: ``PYTHONPATH=src .venv/bin/python benchmarks/stage_order.py`` (about a minute, most of
it compiling the two twins).
"""

import os
from typing import NamedTuple

import numpy as np
from numba import njit

from piezoloop import _kernels as K
from piezoloop import solvers
from piezoloop.api import DIVERGENCE_BOUND, make_scenario
from piezoloop.integrate import DORMAND_PRINCE
from piezoloop.letters import finite_time as F

LoopLettersOrder = NamedTuple("LoopLettersOrder", list(K.Loop.__annotations__.items()))
solvers.register(LoopLettersOrder, K._loop_rhs, outputs_impl=K._loop_outputs, rows=True,
                 scale_after_sum=False)

FiniteTimeLoopLoopOrder = NamedTuple("FiniteTimeLoopLoopOrder",
                                     list(F.FiniteTimeLoop.__annotations__.items()))
solvers.register(FiniteTimeLoopLoopOrder, F._loop_rhs, F._loop_update, scale_after_sum=True)


@njit(cache=False)
def _fixed(P, z0, dt, n, law, a, b, c, bound, rec_t, rec_z, rec_o, z_end):
    return solvers.fixed(P, z0, 0.0, dt, n, 1, law, a, b, c, bound, rec_t, rec_z, rec_o,
                         z_end, np.int64(0))


@njit(cache=False)
def _letter(s, z0, dt, n, mem, a, b, c):
    return solvers.rk_fixed(s, z0, 0.0, dt, n, 1, mem, F.N_OUT, a, b, c)


def _section_v(P, sc, n):
    rec = [np.full(n + 1, np.nan), np.full((n + 1, K.N_STATE), np.nan),
           np.full((n + 1, K.N_OUT), np.nan)]
    m, status, t = _fixed(P, sc.initial.to_state(), 1e-4, n, sc.law, *DORMAND_PRINCE.stages,
                          DIVERGENCE_BOUND, *rec, np.empty(K.N_STATE))
    return rec[1][:m, K.Z_X], status, t


def section_v():
    print("Section V, ode5 at 1e-4 s to 10 s: the loop's order (own) against the letters'")
    print(f"{'run':26s} {'max |dy| um':>12s} {'status own/other':>17s} "
          f"{'t reached own / other s':>24s}")
    for controller in ("corrected", "published"):
        for s in (1, 2, 3, 4):
            for d in ("none", "paper"):
                sc = make_scenario(s, controller, d, warn=False)
                P = sc.loop()
                y, st, t = _section_v(P, sc, 100_000)
                y2, st2, t2 = _section_v(LoopLettersOrder(*P), sc, 100_000)
                m = min(y.size, y2.size)
                dy = float(np.max(np.abs(y[:m] - y2[:m])))
                print(f"{controller}/{s}/{d:20s} {dy:12.3e} {st:8d} / {st2:<6d} "
                      f"{t:11.4f} / {t2:<10.4f}")


def letter():
    print("finite-time letter, ode5 at 1e-4 s to 15 s: the letters' order (own) against the "
          "loop's")
    a, b, c = solvers.ODE5
    n = int(round(F.T_END / F.DT))
    for name, kw in (("as shipped", {}), ("F5 x_hat sign -1", dict(observer_x_sign=-1.0))):
        loop = F.make_loop(**kw)
        mem = np.zeros((2, F.N_Z))
        mem[F.M_BANKS, 0] = mem[F.M_BANKS, 2] = np.inf
        own = F.simulate(loop)
        other = _letter(FiniteTimeLoopLoopOrder(*loop), np.array(F.Z0, dtype=float), F.DT, n,
                        mem, a, b, c)
        key = "rms_observer_error_x_um"   # rms(x_hat - x) after 1 s
        r_own, r_other = F.metrics(*own)[key], F.metrics(*other)[key]
        dx = float(np.nanmax(np.abs(own[1][:, 0] - other[1][:, 0])))
        print(f"  {name:18s} {key}: {r_own:.4f} / {r_other:.4f} um; max |dx| {dx:.3e} um")


if __name__ == "__main__":
    print(f"load average {os.getloadavg()[0]:.2f}")
    section_v()
    letter()
