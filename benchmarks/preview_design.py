"""Gains of the ``corrected-notch`` (or ``corrected-preview``) law by the baselines' rule.

    python benchmarks/preview_design.py [--kind corrected-notch] [--set 1] [--all-corners]

For each candidate (outer double pole p: kappa_1 = 2 p, kappa_I = p^2; inner rate
lambda; observer theta 300) the linearised realistic loop of the set (10 kHz, one sample
of delay, modes at 1 and 3 kHz, creep; ``analysis.loop(controller=kind)``) at the nominal
slope and at the highest ±20 % corner slope of ``baselines.slope_ratios`` (the baselines'
rule, ``tuning.notch_rule``; before issue 20 step 4 this script checked one corner, d_p
+20 %, A_bw -20 %, B_bw +20 %, G_bw +20 %, at the operating point): crossover and peak
sensitivity. The rule (docs/baselines.md section 2, docs/digital.md sections 8 and 10):
the largest crossover with Ms <= 1.35 at both.
``--all-corners`` also prints the worst Ms over the 32 corners (tau varied too), a
stricter figure than the rule's. Prints one line per candidate and the choice.
"""

import argparse
import warnings

from piezoloop import Gains, TABLE_I, analysis, digital, tuning

GRID = ((750.0, 300.0), (1500.0, 300.0), (1500.0, 350.0), (1250.0, 400.0),
        (1750.0, 300.0), (1500.0, 600.0), (1000.0, 300.0), (1000.0, 200.0), (2000.0, 300.0))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kind", default="corrected-notch",
                    choices=("corrected-preview", "corrected-notch"))
    ap.add_argument("--set", type=int, default=1, choices=(1, 2, 3), help="Table I set")
    ap.add_argument("--all-corners", action="store_true",
                    help="also the worst Ms over the 32 corners")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    m = TABLE_I[args.set]
    modes = digital.REALISTIC["modes"]
    print("p (1/s), lambda (1/s): crossover (Hz), Ms nominal, Ms at the highest corner slope"
          + (", Ms worst of 32 corners" if args.all_corners else ""))
    best = None
    for p, lam in GRID:
        g = dict(kappa_1=2.0 * p, kappa_I=p * p, lambda_=lam, theta=300.0)
        res = tuning.notch_rule(m, Gains(**g), controller=args.kind)
        ok = res["passed"]
        line = (f"{p:7.0f} {lam:7.0f}: {res['crossover_hz']:6.1f} {res['ms_nominal']:6.3f} "
                f"{res['ms_high']:6.3f}")
        if args.all_corners:
            worst = max((c.peak_sensitivity if c.stable else float("inf")) for c in (
                analysis.loop(m, g, 1e-4, 1, modes, controller=args.kind, plant=q)
                for q in digital.corner_plants(m)))
            line += f" {worst:6.3f}"
        print(line + ("  ok" if ok else ""), flush=True)
        if ok and (best is None or res["crossover_hz"] > best[0]):
            best = (res["crossover_hz"], g)
    print(f"chosen: {best[1] if best else None}"
          + (f" (crossover {best[0]:.1f} Hz)" if best else ""))


if __name__ == "__main__":
    main()
