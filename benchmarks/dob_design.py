"""The disturbance observer's bandwidth of ``corrected-notch`` (step (1d)) by the rule.

    python benchmarks/dob_design.py [--set 1 2 3]

For each set, ``tuning.dob_rule(TABLE_I[s], digital.NOTCH_GAINS_BY_SET[s])`` (with the
observer off in those gains first): each bandwidth of ``tuning.DOB_GRID_HZ`` checked by
``tuning.notch_rule`` (the linearised realistic loop, the observer's estimate one more state
of the controller, Ms <= 1.35 at the nominal slope and at r_hi, every line set of the
internal model), and the rule's choice, the largest crossover among those that pass
(docs/digital.md section 15). Prints one line per bandwidth, the choice, and whether it is
the suite's ``NOTCH_GAINS_BY_SET[s].dob_hz``.
"""

import argparse
import os
import time

from piezoloop import TABLE_I, digital, tuning


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", type=int, nargs="+", default=[1, 2, 3])
    args = ap.parse_args()
    print(f"load {os.getloadavg()[0]:.2f}")
    for s in args.set:
        t0 = time.perf_counter()
        g = digital.NOTCH_GAINS_BY_SET[s]._replace(dob_hz=0.0)
        res = tuning.dob_rule(TABLE_I[s], g)
        base = tuning.notch_rule(TABLE_I[s], g)
        print(f"set {s}: r_hi {base['slope_ratio']:.3f}; without the observer crossover "
              f"{base['crossover_hz']:.1f} Hz, Ms {base['ms_nominal']:.3f} / "
              f"{base['ms_high']:.3f}")
        for c in res["candidates"]:
            print(f"  f_d {c['dob_hz']:6.1f} Hz  crossover {c['crossover_hz']:6.1f} Hz  "
                  f"(slowest {c['crossover_low_hz']:6.1f})  Ms {c['ms_nominal']:.3f} / "
                  f"{c['ms_high']:.3f}  {'pass' if c['passed'] else 'over'}")
        same = res["dob_hz"] == digital.NOTCH_GAINS_BY_SET[s].dob_hz
        print(f"  choice: {res['dob_hz']:g} Hz ({'the suite' if same else 'NOT the suite'}'s "
              f"{digital.NOTCH_GAINS_BY_SET[s].dob_hz:g}); {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
