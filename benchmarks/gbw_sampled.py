"""The generalized Bouc-Wen plant's sampled loop against the Bouc-Wen plant's, one process.

The realistic sampled loop (``digital.REALISTIC``, corrected law, Table I set 1 as the model,
10 s, the paper's reference) on the Bouc-Wen set 1, on the same set as a generalized model
(betas 0, n = 1: the same bits through ``gbw_advance``), on a bounded generalized set with
betas (n = 1 and n = 1.2: RK4 in u). Each figure is the best of ``--repeat`` runs after a
warm-up, runs interleaved; the ratio is to the Bouc-Wen plant measured in the same run.

Run: ``.venv/bin/python benchmarks/gbw_sampled.py [--repeat 10]``.
"""

import argparse
import os
import time

import piezoloop as pl
from piezoloop import digital
from piezoloop.models import GeneralizedBoucWen

SET1 = pl.TABLE_I[1]
BOUNDED = GeneralizedBoucWen(d_p=1.0773, A_bw=0.40648, B_bw=0.01, G_bw=0.006, beta_2=0.0015,
                             beta_3=-0.001, beta_4=-0.0005, beta_5=0.0005, beta_6=0.0003,
                             tau=1e-3)
CASES = {"Bouc-Wen set 1 (baseline)": SET1,
         "GBW = set 1 (betas 0, n = 1)": GeneralizedBoucWen.from_bouc_wen(SET1),
         "GBW with betas, n = 1": BOUNDED,
         "GBW with betas, n = 1.2": BOUNDED._replace(n_bw=1.2)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--t-end", type=float, default=10.0)
    a = ap.parse_args()
    print(f"load average {os.getloadavg()}")
    best = {}
    for params in CASES.values():      # warm-up (compile)
        pl.simulate(params=params, model=SET1, t_end=0.01, warn=False, **digital.REALISTIC)
    for _ in range(a.repeat):
        for name, params in CASES.items():
            t0 = time.perf_counter()
            pl.simulate(params=params, model=SET1, t_end=a.t_end, warn=False,
                        **digital.REALISTIC)
            best[name] = min(best.get(name, float("inf")), time.perf_counter() - t0)
    base = best["Bouc-Wen set 1 (baseline)"]
    for name, t in best.items():
        print(f"{name:34s} {1e3 * t:8.2f} ms  {t / base:5.2f}x")


if __name__ == "__main__":
    main()
