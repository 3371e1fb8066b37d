"""What moves corrected-notch's Prandtl-Ishlinskii step row (docs/digital.md section 17).

    python benchmarks/pi_step_probe.py

(1) The linearised realistic loops of set 1 (``analysis.loop`` for corrected-notch at the
suite's gains, ``baselines.loop_analysis`` for feedforward-pi): ``|S|`` and ``|P_v S|``,
the response of y to a disturbance at the plant's input in µm of v (``P`` over its branch
slope), at 5-500 Hz. (2) The row's max |e| (set 1, pi-plant, the suite's steps) with one
knob of the suite's gains changed at a time, and whether the written rule
(``tuning.notch_rule``) passes that design: diagnosis, not a design.
"""

import math
import os
import warnings

import numpy as np

import piezoloop as pl
from piezoloop import analysis, baselines, benchmark_suite as bs, digital, tuning


def main():
    warnings.simplefilter("ignore")
    print(f"load {os.getloadavg()[0]:.2f}")
    R = digital.REALISTIC
    model = bs.TABLE_I[1]
    g = digital.NOTCH_GAINS_BY_SET[1]
    a = analysis.loop(model, g, 1e-4, 1, R["modes"], creep=R["creep"],
                      controller="corrected-notch")
    b = baselines.loop_analysis(bs.baseline_tuning("feedforward-pi", 1), model,
                                delay_samples=1, modes=R["modes"], creep=R["creep"])
    print("f (Hz) | |S| corrected-notch, feedforward-pi | |P_v S| corrected-notch, "
          "feedforward-pi")
    for f in (5, 20, 50, 100, 150, 200, 300, 500):
        z = np.exp(2j * math.pi * f * 1e-4)
        row = []
        for x in (a, b):
            L = complex(np.asarray(x.L(z)).ravel()[0])
            P = complex(np.asarray(x.P(z)).ravel()[0]) / x.branch_slope
            row += [abs(1 / (1 + L)), abs(P / (1 + L))]
        print(f"{f:4d} | {row[0]:.3f} {row[2]:.3f} | {row[1]:.4f} {row[3]:.4f}")
    case = bs.references()[6]
    variants = (("the suite's gains", {}), ("two_dof 1", {"two_dof": 1.0}),
                ("dob_hz 0", {"dob_hz": 0.0}), ("internal_model_rate 0",
                                                {"internal_model_rate": 0.0}),
                ("theta 300", {"theta": 300.0}), ("lambda 1000", {"lambda_": 1000.0}))
    for name, change in variants:
        gg = g._replace(**change)
        digital.NOTCH_GAINS_BY_SET[1] = gg
        r = bs.run_one("corrected-notch", case, "pi-plant", 1)
        m = np.asarray(r.t) >= bs.METRICS_FROM_S
        e = float(np.max(np.abs((np.asarray(r.y) - np.asarray(r.y_d))[m])))
        rule = tuning.notch_rule(pl.TABLE_I[1], gg)
        print(f"{name}: max |e| {e:.4g} µm; rule: crossover {rule['crossover_low_hz']:.1f} Hz, "
              f"Ms nominal {rule['ms_nominal']:.4f}, passed {rule['passed']}")
    digital.NOTCH_GAINS_BY_SET[1] = g


if __name__ == "__main__":
    main()
