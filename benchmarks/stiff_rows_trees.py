"""``monte_carlo``'s kernel on this tree and another, alternating: the steps against the grid.

    python benchmarks/stiff_rows_trees.py --old-src DIR [--rounds 3] [--runs 200]

``DIR`` is another tree's ``src`` (``git archive REV src | tar -x -C /tmp/old``), run with
its own numba cache (``/tmp/nbc_stiff_rows_old``); this tree with the environment's. Each
child process times ``_kernels.integrate_stiff_rows`` on the rows of ``monte_carlo(runs,
seed=0)`` (set 1, corrected, spread 0.2, 10 s, rtol = atol = 1e-6: what one worker of
``monte_carlo`` runs), one thread, CPU time of the thread (``time.thread_time``), best of
seven, scored on the table's 1e-4 s grid and on a 1 s grid (the steps alone, nearly); it
prints the counters summed over the rows (accepted, evaluations, rejected, Jacobians) so
that equal work can be checked. The rounds alternate the trees; the last lines are the
ratios of the best times (this tree / the other) and whether the counters agree.
"""

from tree_runs import ROWS_SETUP, SRC, alternate, numbers, parse, timed

CHILD = ROWS_SETUP + r"""
import os, time

def best(record_dt):
    b = math.inf
    for _ in range(7):
        c0 = time.thread_time(); rows(record_dt); b = min(b, time.thread_time() - c0)
    return b

rows(1e-4), rows(1.0)
grid, steps = best(1e-4), best(1.0)
c = rows(1e-4)[3].sum(axis=0)
print(grid, steps, *c, os.getloadavg()[0])
"""


def main():
    a = parse(__doc__, 3, 200)
    here = SRC
    res = {"this": [], "old": []}
    trees = (("old", a.old_src, "/tmp/nbc_stiff_rows_old", a.runs), ("this", here, None, a.runs))
    for k, name, r in alternate(a.rounds, trees, numbers(CHILD)):
        res[name].append(r)
        print(f"round {k} {name:4s}: 1e-4 s grid {r[0]:.4f} s, 1 s grid (steps) "
              f"{r[1]:.4f} s, grid share {r[0] - r[1]:.4f} s; accepted {r[2]:.0f}, "
              f"evaluations {r[3]:.0f}, rejected {r[4]:.0f}, Jacobians {r[5]:.0f}; "
              f"load {r[6]:.2f}", flush=True)
    new = [min(r[i] for r in res["this"]) for i in (0, 1)]
    old = [min(r[i] for r in res["old"]) for i in (0, 1)]
    for label, n_, o_ in (("kernel, 1e-4 s grid", new[0], old[0]),
                          ("steps (1 s grid)", new[1], old[1]),
                          ("the grid's scoring", new[0] - new[1], old[0] - old[1])):
        print(f"{label:20s}: this {n_ * 1e3 / a.runs:.3f} ms a run, other "
              f"{o_ * 1e3 / a.runs:.3f} ms a run (x{n_ / o_:.3f})")
    same = all(res["this"][0][i] == res["old"][0][i] for i in range(2, 6))
    print(f"counters equal: {same}")


if __name__ == "__main__":
    timed(main)
