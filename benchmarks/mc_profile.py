"""Where a ``monte_carlo`` run spends its time: the Rodas5P steps against the scoring grid.

One thread, the rows of ``monte_carlo(n_runs, seed=0)`` (set 1, corrected, spread 0.2,
10 s, rtol = atol = 1e-6) through ``_kernels.integrate_stiff_rows`` directly, best of
``--repeat``; the same rows scored on the 1e-4 s grid of the table and on a 1 s grid
(ten points: the steps alone, nearly), so their difference is the cost of scoring the
grid. CPU time of this thread (``time.thread_time``) beside the wall time, since the
machine is shared. Also the Python around the kernel: ``monte_carlo`` against the kernel
call on the same rows. Prints steps and evaluations per run.

Run: ``.venv/bin/python benchmarks/mc_profile.py [--n-runs 50]``.
"""

import argparse
import math
import os
import time

import numpy as np

import piezoloop as pl
from piezoloop import _kernels as K
from piezoloop.batch import draw_plants, monte_carlo


def best(f, repeat):
    wall = cpu = math.inf
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.thread_time()
        f()
        cpu = min(cpu, time.thread_time() - c0)
        wall = min(wall, time.perf_counter() - w0)
    return wall, cpu


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-runs", type=int, default=50)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    n = args.n_runs
    sc = pl.make_scenario(1, "corrected")
    plants = np.ascontiguousarray(draw_plants(sc.plant, n, 0.2, seed=0))
    P = sc.loop()

    def rows(record_dt):
        n_grid = int(math.floor(10.0 / record_dt + 1e-9)) + 1
        out = np.zeros((n, 5)), np.zeros(n, dtype=np.int64), np.zeros(n), np.zeros((n, 4))
        K.integrate_stiff_rows(plants, P, sc.law, sc.initial.to_state(), 10.0,
                               record_dt, n_grid, 1e-6, 1e-6, 1e-6, 10.0, 10_000_000, 1e6,
                               2.0, *out)
        return out

    rows(1e-4), rows(1.0), monte_carlo(n_runs=2, workers=1)     # load or compile
    print(f"load average {os.getloadavg()[0]:.2f}; {n} runs, one thread")
    w_grid, c_grid = best(lambda: rows(1e-4), args.repeat)
    w_steps, c_steps = best(lambda: rows(1.0), args.repeat)
    w_mc, c_mc = best(lambda: monte_carlo(n_runs=n, workers=1, seed=0), args.repeat)
    counters = rows(1e-4)[3]
    print(f"steps {counters[:, 0].mean():.0f}, rhs evaluations {counters[:, 1].mean():.0f}, "
          f"Jacobians {counters[:, 3].mean():.0f} a run")
    print(f"{'':34s} {'wall ms/run':>12s} {'cpu ms/run':>12s}")
    for name, w, c in (("kernel, 1e-4 s grid (the table)", w_grid, c_grid),
                       ("kernel, 1 s grid (the steps)", w_steps, c_steps),
                       ("the 1e-4 s grid's scoring", w_grid - w_steps, c_grid - c_steps),
                       ("monte_carlo(workers=1)", w_mc, c_mc)):
        print(f"{name:34s} {w / n * 1e3:12.3f} {c / n * 1e3:12.3f}")
    print(f"grid share of the kernel: {(c_grid - c_steps) / c_grid:.2f} (cpu)")


if __name__ == "__main__":
    main()
