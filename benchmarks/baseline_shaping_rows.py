"""The baselines' rows of a full ``piezoloop benchmark`` run, rerun on this tree with the DAC's
noise shaping (4q) on or off (docs/baselines.md "4a, set 3's slow rows").

    python benchmarks/baseline_shaping_rows.py FULL_DIR OUT_DIR [--sets 1 3] [--off]
    python benchmarks/suite_tally.py OUT_DIR --against FULL_DIR

Every row of a baseline (``pi``, ``pi-notch``, ``feedforward``, ``feedforward-pi``) on the
given sets in a condition with a DAC (realistic, corners, pi-plant: the ideal condition has
none, its rows cannot move) is rerun by ``benchmark_suite.run_task`` with
``benchmark_suite.baseline_shaping`` forced to True (``--off``: False), and corrected-notch's
rows of those sets and conditions with its gains of this tree (``NOTCH_GAINS_BY_SET``: a full
run older than its (4q) has them without), the other rows kept;
``OUT_DIR/results.json`` is then tallied against the full run. Prints how many rows moved
and the set's realistic rows of the issue (0.1 Hz, 1 Hz sine, 1 Hz triangle, multi-sine
0.1-20 Hz) before and after. As ``benchmarks/notch_rows.py`` does for corrected-notch.
"""

import argparse
import json
import os
import time

from piezoloop import benchmark_suite as bs

SLOW_ROWS = ("sine 0.1 Hz", "sine 1 Hz", "triangle 1 Hz", "multi-sine 0.1-20 Hz")


def main(full_dir, out_dir, sets, on):
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(full_dir, "results.json")) as f:
        d = json.load(f)
    old = [dict(r) for r in d["rows"]]
    bs.baseline_shaping = lambda set_no: on
    names = [c.name for c in bs.references()]
    t0, n, moved = time.perf_counter(), 0, 0
    for j, r in enumerate(d["rows"]):
        set_no = int(r["plant"].split()[1])
        if (r["controller"] not in bs.BASELINE_KINDS + ("corrected-notch",) or set_no not in sets
                or r["condition"] == "ideal"):
            continue
        new = bs.run_task((r["controller"], names.index(r["reference"]), r["condition"],
                           set_no))
        moved += new.get("max_abs_error_um") != r.get("max_abs_error_um")
        d["rows"][j] = new
        n += 1
        if n % 20 == 0:
            print(f"  {n} rows, {time.perf_counter() - t0:.0f} s", flush=True)
    with open(os.path.join(out_dir, "results.json"), "w") as f:
        json.dump(d, f)
    print(f"{n} rows rerun with the shaping {'on' if on else 'off'}, {moved} with another "
          f"max |e|, in {time.perf_counter() - t0:.1f} s at load {os.getloadavg()[0]:.2f}")
    for set_no in sets:
        print(f"set {set_no} realistic, max |e| (µm) {FULL_DIR_LABEL} -> this run: "
              + ", ".join(SLOW_ROWS))
        for c in bs.BASELINE_KINDS + ("corrected-notch",):
            cells = []
            for ref in SLOW_ROWS:
                pick = [(a, b) for a, b in zip(old, d["rows"]) if a["controller"] == c
                        and a["reference"] == ref and a["condition"] == "realistic"
                        and a["plant"] == f"set {set_no}"]
                a, b = pick[0]
                cells.append(f"{a['max_abs_error_um']:.4f} -> {b['max_abs_error_um']:.4f}")
            print(f"  {c:16s} " + " | ".join(cells))


FULL_DIR_LABEL = "the full run"

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("full_dir")
    ap.add_argument("out_dir")
    ap.add_argument("--sets", type=int, nargs="+", default=[1, 3])
    ap.add_argument("--off", action="store_true", help="the shaping off (the default: on)")
    a = ap.parse_args()
    main(a.full_dir, a.out_dir, a.sets, not a.off)
