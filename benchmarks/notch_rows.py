"""``corrected-notch``'s rows of a full ``piezoloop benchmark`` run, rerun on this tree.

    python benchmarks/notch_rows.py FULL_DIR OUT_DIR [FIELD=VALUE:SETS]
    python benchmarks/notch_rows.py /tmp/p7/bfull OUT two_dof=1:1,3

Every ``corrected-notch`` row of ``FULL_DIR/results.json`` is rerun by
``benchmark_suite.run_task`` (its task is a pure function: seeded noise); the other
controllers' rows are kept. ``OUT_DIR/results.json`` can then be tallied against the full
run (``benchmarks/suite_tally.py OUT_DIR --against FULL_DIR``): a change to corrected-notch's
step alone, measured on every row without the full suite's 9 minutes (docs/digital.md
section 14). Prints how many rows moved. ``FIELD=VALUE:SETS`` reruns them with one field
of ``digital.NOTCH_GAINS_BY_SET`` replaced on the sets listed (an option measured before it
is switched on in the suite, docs/digital.md section 17).
"""

import json
import os
import sys
import time

from piezoloop import benchmark_suite as bs, digital


def override(spec):
    """``FIELD=VALUE:SETS`` -> that field of the sets' suite gains replaced."""
    field, rest = spec.split("=")
    value, sets = rest.split(":")
    for s in sets.split(","):
        g = digital.NOTCH_GAINS_BY_SET[int(s)]
        digital.NOTCH_GAINS_BY_SET[int(s)] = g._replace(**{field: float(value)})
    print(f"{field} = {value} on set(s) {sets}")


def main(full_dir, out_dir, spec=None):
    if spec:
        override(spec)
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(full_dir, "results.json")) as f:
        d = json.load(f)
    names = [c.name for c in bs.references()]
    t0, n, moved = time.perf_counter(), 0, 0
    for j, r in enumerate(d["rows"]):
        if r["controller"] != "corrected-notch":
            continue
        task = ("corrected-notch", names.index(r["reference"]), r["condition"],
                int(r["plant"].split()[1]))
        new = bs.run_task(task)
        moved += new.get("max_abs_error_um") != r.get("max_abs_error_um")
        d["rows"][j] = new
        n += 1
    with open(os.path.join(out_dir, "results.json"), "w") as f:
        json.dump(d, f)
    print(f"{n} rows rerun, {moved} with another max |e|, in "
          f"{time.perf_counter() - t0:.1f} s at load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main(*sys.argv[1:4])
