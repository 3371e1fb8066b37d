"""The tally of a ``piezoloop benchmark`` run: piezoloop's better law against the best
baseline, by condition, and every loss with its numbers (docs/baselines.md 4a).

    python benchmarks/suite_tally.py DIR [--against OLD_DIR]

DIR holds ``results.json``. The suite's own references (the first seven) and the field's
(the rest) are counted apart, as docs/baselines.md does; the margins are
``benchmark_suite.margins`` (a law whose gains break the rule on a set does not contend) and
the tally ``benchmark_suite.tally`` (a loss by at most 5 % or 1 nm is a tie). With
``--against`` the comparisons whose outcome changed between the two runs are listed too.
"""

import argparse
import json
import os

from piezoloop import benchmark_suite as S


def outcome(m):
    return ("win", "tie", "loss")[[i for i, n in enumerate(S.tally([m])) if n][0]]


def load(d):
    rows = json.load(open(os.path.join(d, "results.json")))["rows"]
    own = {c.name for c in S.references()[:S.N_SUITE_REFERENCES]}
    marg = S.margins(rows)
    return [m for m in marg if m["reference"] in own], [m for m in marg if m["reference"] not in own]


def report(name, marg):
    w, t, l = S.tally(marg)
    print(f"{name}: {len(marg)} comparisons, wins {w}, ties {t}, losses {l}")
    for cond in ("ideal", "realistic", "corners", "pi-plant"):
        sub = [m for m in marg if m["condition"] == cond]
        if sub:
            print(f"  {cond}: {' / '.join(map(str, S.tally(sub)))}")
    for m in marg:
        if outcome(m) == "loss":
            print(f"  loss: {m['reference']}, {m['condition']}, {m['plant']}: {m['law']} "
                  f"{S._f(m['corrected_um'])} against {m['best_baseline']} "
                  f"{S._f(m['best_baseline_um'])} (x{m['ratio']:.2f})")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir")
    ap.add_argument("--against")
    a = ap.parse_args(argv)
    own, field = load(a.dir)
    report("the suite's references", own)
    report("the field's references", field)
    if a.against:
        old = {(m["reference"], m["condition"], m["plant"]): m for part in load(a.against)
               for m in part}
        for m in own + field:
            k = (m["reference"], m["condition"], m["plant"])
            if k in old and outcome(old[k]) != outcome(m):
                o = old[k]
                print(f"  changed: {k}: {outcome(o)} ({o['law']} {S._f(o['corrected_um'])} vs "
                      f"{S._f(o['best_baseline_um'])}) -> {outcome(m)} ({m['law']} "
                      f"{S._f(m['corrected_um'])} vs {S._f(m['best_baseline_um'])})")


if __name__ == "__main__":
    main()
