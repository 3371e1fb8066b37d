"""Gains of ``corrected-notch`` with the internal model of the reference (3i), by the
baselines' rule: ``digital.NOTCH_GAINS_BY_SET``.

    python benchmarks/internal_model_design.py [--set 1] [--without] [--lines-hz 5]

For each candidate (outer double pole p: kappa_1 = 2 p, kappa_I = p^2; inner rate lambda;
observer theta; the internal model's rate g, its lines at 5, 10, 15 and 20 Hz, which hold
every line set of the suite's references) the linearised realistic loop of the set (10 kHz,
one sample of delay, modes at 1 and 3 kHz; ``analysis.loop(controller="corrected-notch")``)
at the nominal plant and at the highest-slope ±20 % corner (d_p +20 %, A_bw -20 %,
B_bw +20 %, G_bw +20 %): crossover and peak sensitivity. The rule (docs/baselines.md
section 2): the largest crossover with Ms <= 1.35 at both. The candidates are the ones
this design went through (docs/digital.md section 10): the best (p, lambda, theta) of a
7 x 5 x 5 scan without the model with Ms headroom, each with a few rates g.
``--without`` runs the same candidates with g = 0 (what the internal model costs in Ms);
``--lines-hz 50`` checks the 50 Hz sine's one line instead of 5-20 Hz.
"""

import argparse
import warnings

from piezoloop import Gains, TABLE_I, analysis, digital

CANDIDATES = {   # set: (p, lambda, theta, g)
    1: ((1500., 350., 300., 2.), (1500., 350., 200., 5.), (1750., 300., 200., 2.),
        (1750., 300., 200., 3.), (1750., 300., 200., 4.), (1750., 300., 200., 5.),
        (2000., 300., 200., 2.)),
    2: ((1500., 300., 200., 1.), (1500., 300., 200., 2.), (1500., 300., 200., 5.)),
    3: ((1750., 400., 200., 5.), (1750., 400., 200., 10.), (2000., 300., 300., 10.),
        (1750., 500., 200., 5.)),
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", type=int, default=1, choices=(1, 2, 3), help="Table I set")
    ap.add_argument("--without", action="store_true", help="the candidates with g = 0")
    ap.add_argument("--lines-hz", type=float, default=5.0,
                    help="the internal model's fundamental (5: lines 5-20 Hz; 50: one line)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    m = TABLE_I[args.set]
    modes = digital.REALISTIC["modes"]
    high = m._replace(d_p=1.2 * m.d_p, A_bw=0.8 * m.A_bw, B_bw=1.2 * m.B_bw, G_bw=1.2 * m.G_bw)
    print("p (1/s), lambda (1/s), theta (1/s), g (1/s): crossover (Hz), Ms nominal, "
          "Ms highest-slope corner")
    best = None
    for p, lam, theta, g in CANDIDATES[args.set]:
        g = 0.0 if args.without else g
        gains = Gains(kappa_1=2.0 * p, kappa_I=p * p, lambda_=lam, theta=theta,
                      internal_model_rate=g, internal_model_hz=args.lines_hz)
        a = analysis.loop(m, gains, 1e-4, 1, modes, controller="corrected-notch")
        b = analysis.loop(m, gains, 1e-4, 1, modes, controller="corrected-notch", plant=high)
        ms_a = a.peak_sensitivity if a.stable else float("inf")
        ms_b = b.peak_sensitivity if b.stable else float("inf")
        ok = ms_a <= 1.35 and ms_b <= 1.35
        print(f"{p:6.0f} {lam:5.0f} {theta:5.0f} {g:5.1f}: {a.crossover_hz:6.1f} "
              f"{ms_a:6.3f} {ms_b:6.3f}" + ("  ok" if ok else ""), flush=True)
        if ok and (best is None or a.crossover_hz > best[0]):
            best = (a.crossover_hz, gains._replace(internal_model_hz=0.0))
    print(f"chosen: {best[1] if best else None}"
          + (f" (crossover {best[0]:.1f} Hz)" if best else ""))
    print(f"digital.NOTCH_GAINS_BY_SET[{args.set}]: {digital.NOTCH_GAINS_BY_SET[args.set]}")


if __name__ == "__main__":
    main()
