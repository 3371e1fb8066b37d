"""One step edge sample by sample: the error and the command of ``corrected-notch`` and
``feedforward-pi`` every 0.5 ms from 1 ms before the edge to 25 ms after (docs/digital.md
section 17: where the Prandtl-Ishlinskii plant's ramp error is made).

    python benchmarks/step_trace.py SET CONDITION REFERENCE_INDEX EDGE_S
    python benchmarks/step_trace.py 1 pi-plant 6 3.6
"""

import os
import sys

import numpy as np

from piezoloop import benchmark_suite as bs

set_no, cond, ref, edge = int(sys.argv[1]), sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
case = bs.references()[ref]
R = {}
for c in ("corrected-notch", "feedforward-pi"):
    R[c] = bs.run_one(c, case, cond, set_no)
t = np.asarray(R["feedforward-pi"].t)
print(f"load {os.getloadavg()[0]:.2f}; {case.name}, {cond}, set {set_no}, edge {edge} s")
w = (t >= edge - 0.001) & (t < edge + 0.025)
a, b = R["corrected-notch"], R["feedforward-pi"]
ea = np.asarray(a.y) - np.asarray(a.y_d)
eb = np.asarray(b.y) - np.asarray(b.y_d)
ua, ub = np.asarray(a.u), np.asarray(b.u)
for i in np.nonzero(w)[0][::5]:
    print(f"{(t[i] - edge) * 1e3:6.1f} ms  y_d {np.asarray(a.y_d)[i]:8.3f}  e: corrected-notch "
          f"{ea[i]:8.4f} feedforward-pi {eb[i]:8.4f} µm;  u {ua[i]:8.3f} {ub[i]:8.3f}, "
          f"difference {ua[i] - ub[i]:7.3f} V")
