"""The ``corrected-notch`` rows whose max |e| differs between two ``piezoloop benchmark``
results (e.g. ``benchmarks/notch_rows.py`` with an override against the full run), each
with both figures and their ratio, smallest ratio first (docs/digital.md section 19).

    python benchmarks/rows_moved.py NEW_DIR OLD_DIR
"""

import json
import os
import sys


def main(new_dir, old_dir):
    rows = [json.load(open(os.path.join(d, "results.json")))["rows"] for d in (new_dir, old_dir)]
    moved = []
    for new, old in zip(*rows):
        if new["controller"] != "corrected-notch":
            continue
        e1, e0 = new.get("max_abs_error_um"), old.get("max_abs_error_um")
        if e1 != e0 and e0:
            moved.append((e1 / e0, new["reference"], new["condition"], new["plant"], e0, e1))
    moved.sort()
    print(f"{len(moved)} rows moved; {sum(m[0] < 0.995 for m in moved)} fall and "
          f"{sum(m[0] > 1.005 for m in moved)} rise by more than 0.5 %")
    for m in moved:
        print("x%.3f  %s | %s | %s: %.4g -> %.4g µm" % m)


if __name__ == "__main__":
    main(*sys.argv[1:3])
