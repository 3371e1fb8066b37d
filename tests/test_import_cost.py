"""``import piezoloop`` stays light: the heavy optional modules load on first use.

The warm CLI budget (docs/performance.md, under 2 s) is mostly import time;
scipy.interpolate alone cost about 0.4 s when ``signals`` imported it at the top.
"""

import subprocess
import sys

HEAVY = ("scipy.interpolate", "scipy.optimize", "scipy.signal", "matplotlib", "dask", "control")


def test_import_piezoloop_loads_no_heavy_module():
    code = ("import sys, piezoloop\n"
            f"print([m for m in {HEAVY!r} if m in sys.modules])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_sampled_signal_still_builds_its_spline():
    import numpy as np

    from piezoloop.signals import Sampled

    t = np.linspace(0.0, 1.0, 1001)
    s = Sampled(t, np.sin(2 * np.pi * t))
    v, v_dot, _ = s.evaluate(np.array([0.25, 0.5]))
    assert np.allclose(v, [1.0, 0.0], atol=1e-9)
    assert np.allclose(v_dot, [0.0, -2 * np.pi], atol=1e-6)
