"""The disturbance observer's bandwidth of ``corrected-notch`` (step (1d)) by the rule, and
the whole design re-derived with it in the loop.

    python benchmarks/dob_design.py [--set 1 2 3] [--joint]

For each set, ``tuning.dob_rule(TABLE_I[s], digital.NOTCH_GAINS_BY_SET[s])`` (with the
observer off in those gains first): each bandwidth of ``tuning.DOB_GRID_HZ`` checked by
``tuning.notch_rule`` (the linearised realistic loop, the observer's estimate one more state
of the controller, Ms <= 1.35 at the nominal slope and at r_hi, every line set of the
internal model), and the rule's choice, the largest crossover among those that pass
(docs/digital.md section 15). Prints one line per bandwidth, the choice, and whether it is
the suite's ``NOTCH_GAINS_BY_SET[s].dob_hz``.

``--joint``: instead, ``tuning.notch_design(TABLE_I[s], start)``, the rule applied to p,
lambda, theta, g and dob_hz together on ``tuning.NOTCH_GRID`` (a local search: each round
every design one grid step away in one or two knobs), from the design of section 10 with
``dob_rule``'s bandwidth; prints each round's design, the choice, and whether it is the
suite's ``NOTCH_GAINS_BY_SET[s]`` (docs/digital.md section 15.1).
"""

import argparse
import os
import time

from piezoloop import TABLE_I, digital, tuning


def describe(g):
    return (f"p {0.5 * g.kappa_1:g}, lambda {g.lambda_:g}, theta {g.theta:g}, "
            f"g {g.internal_model_rate:g}, dob_hz {g.dob_hz:g}")


def figures(r):
    return (f"crossover {r['crossover_low_hz']:.2f} Hz, Ms {r['ms_nominal']:.3f} / "
            f"{r['ms_high']:.3f}")


def joint(s, start):
    t0 = time.perf_counter()
    res = tuning.notch_design(TABLE_I[s], start)
    print(f"set {s}: start {describe(start)}: {figures(res['start_result'])}")
    for g, fc in res["rounds"]:
        print(f"  round: {describe(g)}: crossover {fc:.2f} Hz")
    same = res["gains"] == digital.NOTCH_GAINS_BY_SET[s]
    print(f"  choice: {describe(res['gains'])}: {figures(res['result'])}; "
          f"{'converged' if res['converged'] else 'NOT converged'}, {res['evaluated']} "
          f"designs in {time.perf_counter() - t0:.1f} s; "
          f"{'the suite' if same else 'NOT the suite'}'s NOTCH_GAINS_BY_SET[{s}]", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--joint", action="store_true",
                    help="re-derive p, lambda, theta, g and dob_hz together")
    args = ap.parse_args()
    print(f"load {os.getloadavg()[0]:.2f}")
    for s in args.set:
        if args.joint:
            g0 = digital.NOTCH_GAINS_BY_SET[s]._replace(dob_hz=0.0)
            joint(s, tuning.dob_rule(TABLE_I[s], g0)["gains"])
            continue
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
