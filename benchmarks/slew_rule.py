"""The baselines' rule (``tuning.notch_rule``) on each set's suite gains with the slew
switches of docs/digital.md section 19 on and off: the switches act where the reference
moves faster than the slew allows or comes to rest after a move the law did not follow,
which the linearised loop never sees; this prints the rule's figures both ways.

    python benchmarks/slew_rule.py [FIELD=VALUE ...]
    python benchmarks/slew_rule.py pre_reverse=0.15 slew_hold=1
"""

import os
import sys
import warnings

import piezoloop as pl
from piezoloop import digital, tuning


def main(argv):
    over = {kv.split("=")[0]: float(kv.split("=")[1]) for kv in argv}
    print(f"load {os.getloadavg()[0]:.2f}; on: {over}")
    for s in (1, 2):
        for g in (digital.NOTCH_GAINS_BY_SET[s], digital.NOTCH_GAINS_BY_SET[s]._replace(**over)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                v = tuning.notch_rule(pl.TABLE_I[s], g)
            print(f"set {s} {'on ' if g != digital.NOTCH_GAINS_BY_SET[s] else 'off'}: "
                  f"{v}")


if __name__ == "__main__":
    main(sys.argv[1:])
