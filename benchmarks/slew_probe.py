"""corrected-notch's step rows with one set's suite gains changed (docs/digital.md section 19):
each row's max |e| (µm, the worst of the 32 corners on ``corners``) with the suite's gains
and with each override, and their ratio, in one run.

    python benchmarks/slew_probe.py SET:CONDITION:REF[,...] FIELD=VALUE[;FIELD=VALUE] ...
    python benchmarks/slew_probe.py 1:corners:6,1:corners:12 ref_slew=0.9 "ref_slew=0.8;slew_hold=1"

REF indexes ``benchmark_suite.references()`` (6: the suite's steps, 11 and 12: the field's
10 % and 80 % steps). The measured error is against the reference, as the suite's.
"""

import os
import sys
import time

from piezoloop import digital

from step_rows import worst_run
from piezoloop import benchmark_suite as bs


def main(argv):
    rows = [tuple(r.split(":")) for r in argv[0].split(",")]
    variants = [dict((kv.split("=")[0], float(kv.split("=")[1])) for kv in v.split(";"))
                for v in argv[1:]]
    base = {n: g for n, g in digital.NOTCH_GAINS_BY_SET.items()}
    print(f"load {os.getloadavg()[0]:.2f}")
    for set_no, cond, ref in rows:
        set_no, ref = int(set_no), int(ref)
        case = bs.references()[ref]
        t0 = time.perf_counter()
        digital.NOTCH_GAINS_BY_SET[set_no] = base[set_no]
        e0 = worst_run("corrected-notch", case, cond, set_no)[0]
        out = [f"set {set_no} {cond} {case.name}: suite {e0:.4g}"]
        for v in variants:
            digital.NOTCH_GAINS_BY_SET[set_no] = base[set_no]._replace(**v)
            e = worst_run("corrected-notch", case, cond, set_no)[0]
            out.append(f"{v} {e:.4g} (x{e / e0:.3f})")
        digital.NOTCH_GAINS_BY_SET[set_no] = base[set_no]
        print("; ".join(out) + f"  [{time.perf_counter() - t0:.0f} s]", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
