"""Gains of ``corrected-notch`` with the internal model of the reference (3i), by the
baselines' rule: ``digital.NOTCH_GAINS_BY_SET``.

    python benchmarks/internal_model_design.py [--set 1] [--scan] [--without] [--old-rule]

The rule (docs/baselines.md section 2, ``tuning.notch_rule``): the largest crossover whose
linearised realistic loop (10 kHz, one sample of delay, modes at 1 and 3 kHz, creep;
``analysis.loop(controller="corrected-notch")``) is stable with Ms <= 1.35 at the nominal
slope and at the highest ±20 % corner slope, ``r_hi`` of ``baselines.slope_ratios`` (the
largest ratio of a corner's branch slope to the model's along the model's loop, the figure
feedforward-pi is tuned with: set 1 1.55, set 2 6.02, set 3 1.22), the internal model's
lines at 5, 10, 15, 20 Hz and, separately, the 50 Hz sine's one line.

Candidates: the outer double pole p (kappa_1 = 2 p, kappa_I = p^2), the inner rate lambda,
the observer's theta, the floor b_min on the slope the law divides by, and the internal
model's rate g. Without ``--scan`` the script checks the short list below (the scan's best
per set and their neighbours); ``--scan`` runs the grid (P x LAMBDA x THETA x B_MIN without
the model, then G on the five fastest passing designs). The choice: the passing design with
the largest ``crossover_low_hz`` of ``tuning.notch_rule`` (the crossover where the law's
loop is slowest: with b_min above the model's smallest slope the loop gain falls there by
b_model / b_min; otherwise the rule's crossover itself, docs/digital.md section 13).
``--without``: the candidates with g = 0. ``--old-rule``: also Ms at the one corner the
rule of issue 20 step 3 used (d_p +20 %, A_bw -20 %, B_bw +20 %, G_bw +20 % at the
operating point), for comparison. One line per candidate and the choice.
"""

import argparse
import itertools
import math
import warnings

from piezoloop import Gains, TABLE_I, analysis, baselines, digital, tuning

CANDIDATES = {   # set: (p, lambda, theta, g[, b_min])
    1: ((1500., 350., 300., 2.), (1750., 300., 200., 3.), (1750., 300., 200., 4.),
        (1750., 300., 200., 5.), (1750., 350., 200., 0.), (2000., 300., 200., 2.)),
    2: ((1250., 80., 50., 0.), (1250., 60., 50., 1.), (1250., 60., 50., 2.),
        (1250., 80., 50., 1.), (1250., 80., 200., 1., 0.2), (1250., 80., 200., 2., 0.2),
        (1250., 100., 200., 0., 0.2), (1250., 100., 200., 2., 0.3),
        (1250., 150., 200., 0., 0.3), (1500., 250., 200., 0., 0.5), (1500., 300., 200., 2.)),
    3: ((1750., 400., 200., 5.), (1750., 400., 200., 10.), (1750., 400., 200., 12.),
        (2000., 300., 300., 10.), (1750., 500., 200., 5.)),
}
P = (400., 500., 600., 800., 1000., 1250., 1500., 1750., 2000., 2500.)
LAMBDA = (100., 150., 200., 250., 300., 400., 500.)
THETA = (100., 200., 300., 500.)
G = (0.5, 1., 2., 4., 5., 10.)
B_MIN = (Gains().b_min, 0.2, 0.3)
"""b_min (µm/V) of the scan; a value below the model's smallest slope (sets 1 and 3, and the
default 0.01 everywhere) leaves the law as it is and is scanned once."""


def gains_of(p, lam, theta, g, b_min=Gains().b_min):
    return Gains(kappa_1=2.0 * p, kappa_I=p * p, lambda_=lam, theta=theta,
                 internal_model_rate=g, b_min=b_min)


def old_rule_ms(m, gains):
    """Ms at the one corner of the rule before (its operating point, the 5-20 Hz lines)."""
    high = m._replace(d_p=1.2 * m.d_p, A_bw=0.8 * m.A_bw, B_bw=1.2 * m.B_bw, G_bw=1.2 * m.G_bw)
    a = analysis.loop(m, gains._replace(internal_model_hz=5.0), 1e-4, 1,
                      digital.REALISTIC["modes"], controller="corrected-notch", plant=high)
    return a.peak_sensitivity if a.stable else math.inf


def line(cand, res, extra=""):
    p, lam, theta, g, b_min = (tuple(cand) + (Gains().b_min,))[:5]
    return (f"{p:6.0f} {lam:5.0f} {theta:5.0f} {g:5.1f} {b_min:5.2f}: "
            f"{res['crossover_hz']:6.1f} {res['crossover_low_hz']:6.1f} "
            f"{res['ms_nominal']:6.3f} {res['ms_high']:6.3f} (r_hi {res['slope_ratio']:.2f})"
            f"{extra}" + ("  ok" if res["passed"] else ""))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", type=int, default=1, choices=(1, 2, 3), help="Table I set")
    ap.add_argument("--scan", action="store_true", help="the whole grid, not the short list")
    ap.add_argument("--without", action="store_true", help="the candidates with g = 0")
    ap.add_argument("--old-rule", action="store_true",
                    help="also Ms at the old rule's one corner")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    m = TABLE_I[args.set]
    first = tuning.notch_rule(m, gains_of(1000., 300., 300., 0.))
    print(f"set {args.set}: highest corner slope ratio r_hi = {first['slope_ratio']:.3f}")
    print("p (1/s), lambda (1/s), theta (1/s), g (1/s), b_min (µm/V): crossover (Hz), "
          "crossover where the loop is slowest (Hz), Ms nominal, Ms at r_hi (worst of the "
          "line sets)"
          + (", Ms at the old rule's corner" if args.old_rule else ""))
    if args.scan:
        passing = []
        b_low = baselines.branch_slopes(m)[0]
        b_mins = [b for b in B_MIN if b == B_MIN[0] or b > b_low]
        for p, lam, theta, b_min in itertools.product(P, LAMBDA, THETA, b_mins):
            res = tuning.notch_rule(m, gains_of(p, lam, theta, 0.0, b_min))
            print(line((p, lam, theta, 0.0, b_min), res), flush=True)
            if res["passed"]:
                passing.append((res["crossover_low_hz"], (p, lam, theta, b_min)))
        cands = [c[:3] + (g, c[3]) for _, c in sorted(passing, reverse=True)[:5] for g in G]
    else:
        cands = [c[:3] + ((0.0,) if args.without else c[3:4]) + c[4:]
                 for c in CANDIDATES[args.set]]
    best = None
    for cand in cands:
        res = tuning.notch_rule(m, gains_of(*cand))
        extra = f" {old_rule_ms(m, gains_of(*cand)):6.3f}" if args.old_rule else ""
        print(line(cand, res, extra), flush=True)
        if res["passed"] and (best is None or res["crossover_low_hz"] > best[0]):
            best = (res["crossover_low_hz"], gains_of(*cand))
    print(f"chosen: {best[1] if best else None}"
          + (f" (crossover {best[0]:.1f} Hz)" if best else ""))
    print(f"digital.NOTCH_GAINS_BY_SET[{args.set}]: {digital.NOTCH_GAINS_BY_SET[args.set]}")


if __name__ == "__main__":
    main()
