"""Make ``tests/data/law_rhs.npz``: the closed-loop right-hand side at seeded states.

Run from the repository root on the commit whose bits are to be pinned
(``PYTHONPATH=src python tests/data/make_law_rhs.py``); it was run on c005d85,
the commit before the laws became units (``piezoloop.laws``, the kernel law
units and one assembler). ``tests/test_laws.py`` asserts that the assembled
right-hand side (``closed_loop_rhs``) still gives these bits.

For each case ``KEY`` = ``SET/CONTROLLER/DISTURBANCE/H_SAT``: ``KEY/t`` (n,),
``KEY/z`` (n, 6) and the outputs ``KEY/dz`` (n, 6), ``KEY/out`` (n, 5). Set 2
is also sampled with |h_hat| near 80 µm, where the corrected law's dither (C7)
acts (``KEY`` ending ``/dither``).
"""

from pathlib import Path

import numpy as np

from piezoloop import _kernels as K
from piezoloop.api import make_scenario

OUT = Path(__file__).resolve().parent / "law_rhs.npz"
N = 40
SCALE = np.array([50.0, 5.0, 50.0, 5.0, 50.0, 0.1])


def cases():
    """(key, scenario keywords, seeded states and times)."""
    rng = np.random.default_rng(20261215)
    for set_number in (1, 2, 3, 4):
        for controller in ("open-loop", "published", "corrected"):
            for disturbance in ("none", "paper"):
                for h_sat in (0.0, 3.0):
                    z = rng.normal(0.0, SCALE, size=(N, 6))
                    t = rng.uniform(0.0, 10.0, size=N)
                    yield (f"{set_number}/{controller}/{disturbance}/{h_sat:g}",
                           dict(set=set_number, controller=controller, disturbance=disturbance,
                                h_sat=h_sat, u_amplitude=40.0), t, z)
    for controller in ("published", "corrected"):
        z = rng.normal(0.0, SCALE, size=(N, 6))
        z[:, 3] = rng.choice([-1.0, 1.0], size=N) * rng.uniform(70.0, 90.0, size=N)
        t = rng.uniform(0.0, 10.0, size=N)
        yield (f"2/{controller}/none/0/dither",
               dict(set=2, controller=controller, disturbance="none", h_sat=0.0), t, z)


def evaluate(kw, t, z):
    """dz and out of ``closed_loop_rhs`` at every (t, z)."""
    sc = make_scenario(warn=False, **kw)
    P = sc.loop()
    dz, out = np.empty((t.size, 6)), np.empty((t.size, K.N_OUT))
    for i in range(t.size):
        K.closed_loop_rhs(t[i], z[i], P, sc.law, dz[i], out[i])
    return dz, out


def main():
    data = {}
    for key, kw, t, z in cases():
        dz, out = evaluate(kw, t, z)
        data.update({f"{key}/t": t, f"{key}/z": z, f"{key}/dz": dz, f"{key}/out": out})
    np.savez_compressed(OUT, **data)
    print(f"wrote {OUT} ({len(data) // 4} cases)")


if __name__ == "__main__":
    main()
