"""``corrected-notch``'s rows of a full ``piezoloop benchmark`` run, rerun on this tree.

    python benchmarks/notch_rows.py FULL_DIR OUT_DIR [--with SET:FIELD=VALUE ...]
    python benchmarks/notch_rows.py /tmp/p7/bfull OUT --with 1:two_dof=1 --with 3:two_dof=1

Every ``corrected-notch`` row of ``FULL_DIR/results.json`` is rerun by
``benchmark_suite.run_task`` (its task is a pure function: seeded noise); the other
controllers' rows are kept. ``OUT_DIR/results.json`` can then be tallied against the full
run (``benchmarks/suite_tally.py OUT_DIR --against FULL_DIR``): a change to corrected-notch's
step alone, measured on every row without the full suite's 9 minutes (docs/digital.md
section 14). Prints how many rows moved. ``--with 2:b_warn=0.5333`` reruns them with a field
of a set's ``digital.NOTCH_GAINS_BY_SET`` entry replaced (a structure's option measured
before it is written into the table; docs/digital.md sections 16 and 17).
"""

import argparse
import json
import os
import time

from piezoloop import benchmark_suite as bs, digital


def main(full_dir, out_dir):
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
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("full_dir")
    ap.add_argument("out_dir")
    ap.add_argument("--with", dest="overrides", action="append", default=[],
                    metavar="SET:FIELD=VALUE")
    a = ap.parse_args()
    for o in a.overrides:
        set_no, kv = o.split(":", 1)
        field, value = kv.split("=", 1)
        g = digital.NOTCH_GAINS_BY_SET[int(set_no)]
        digital.NOTCH_GAINS_BY_SET[int(set_no)] = g._replace(**{field: float(value)})
        print(f"set {set_no}: {field} = {float(value)}")
    main(a.full_dir, a.out_dir)
