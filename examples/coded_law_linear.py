"""
Why the law as coded tracks and the law as printed does not
===========================================================

The law as coded has (A - kappa_1) in (8), the law as printed (A + kappa_1).
Prints, for each Table I set, the loop (8), (21) linearised in the states
(x_tilde, e) (``piezoloop.control.linearised_loop``, docs/corrected-law.md
section 4): the inner gain g at h = 0, det, trace and eigenvalues for the
printed and the coded sign; then the same eigenvalues read off the compiled
right-hand side (central differences of ``_kernels.closed_loop_rhs`` on the
linear plant B_bw = G_bw = 0, k_1 = 0), which add the observer's two and two
zeros; without ``--quick`` also the range of g along the coded law's runs
(ode5, 1e-4 s, 10 s), the eigenvalues at its ends, and how often u_dot
reverses with and without the square-root term of (21) (k_1 = 20 and 0).
The figure shows the eigenvalues of both linearised loops in the complex plane.
"k_1 band": the ``|e_hat|`` below which that term's local gain k_1 / (2 sqrt|e|)
lifts the inner rate past 1/tau, where the linearisation no longer holds.

Run: ``python examples/coded_law_linear.py [--quick]``
"""

import argparse

import matplotlib.pyplot as plt
import numpy as np

import piezoloop as pl
from piezoloop import _kernels as K
from piezoloop.control import inner_gain, linearised_loop
from piezoloop.observer import error_matrix

GAINS = pl.laws.PublishedAsCodedGains()
TITLE = ("Why the law as coded, (A - kappa_1) in (8), tracks and the printed (A + kappa_1) "
         "does not.")


def eig_text(M):
    return ", ".join(f"{z.real:.4g}" + (f"{z.imag:+.4g}j" if abs(z.imag) > 0 else "")
                     for z in sorted(np.linalg.eigvals(M), key=lambda z: (z.real, z.imag)))


def kernel_eigenvalues(params, controller):
    """Eigenvalues (1/s) of the compiled loop's Jacobian on the linear plant, k_1 = 0."""
    linear = params._replace(B_bw=0.0, G_bw=0.0)
    sc = pl.make_scenario(params=linear, controller=controller, k_1=0.0, warn=False)
    P = sc.loop()
    z0, t, n = np.array([3.0, -2.0, 0.5, 0.1, 1.0, 0.0]), 0.3, 6
    J = np.empty((n, n))
    f_up, f_down, out = np.empty(n), np.empty(n), np.empty(K.N_OUT)
    for j in range(n):
        step = 1e-3 * max(1.0, abs(z0[j]))
        up, down = z0.copy(), z0.copy()
        up[j] += step
        down[j] -= step
        K.closed_loop_rhs(t, up, P, sc.law, f_up, out)
        K.closed_loop_rhs(t, down, P, sc.law, f_down, out)
        J[:, j] = (f_up - f_down) / (2.0 * step)
    return np.linalg.eigvals(J)


def sqrt_band(g, tau):
    """|e_hat| (µm) below which the square-root term of (21) lifts the inner rate past 1/tau.

    Its local gain k_1 / (2 sqrt|e|) adds g k_1 / (2 k_2 sqrt|e|) to g; the sum exceeds
    1/tau for sqrt|e| < g k_1 / (2 k_2 (1/tau - g)). None where g <= 0.
    """
    if g <= 0.0:
        return None
    return (g * GAINS.k_1 / (2.0 * GAINS.k_2 * (1.0 / tau - g))) ** 2


def band_text(b):
    return "-" if b is None else f"{b:.2g}"


def reversals(r, t_from=2.0):
    """Sign changes of u_dot per second over t >= t_from."""
    m = r.t >= t_from
    return np.count_nonzero(np.diff(np.sign(r.u_dot[m])) != 0) / (r.t[-1] - t_from)


def distance(a, b):
    """Largest distance from a point of either set to the nearest point of the other."""
    return max(max(np.min(np.abs(b - x)) for x in a), max(np.min(np.abs(a - x)) for x in b))


def main(argv=None):
    ap = argparse.ArgumentParser(description=TITLE)
    ap.add_argument("--quick", action="store_true", help="skip the 10 s runs")
    args = ap.parse_args(argv)
    kappa = GAINS.kappa_1
    print("| set | d_p - A_bw (µm/V) | g at h = 0 (1/s) | printed: det, trace | "
          "printed eigenvalues (1/s) | coded: det, trace | coded eigenvalues (1/s) | "
          "k_1 band (µm) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    checks = []
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    for s, p in pl.TABLE_I.items():
        g = float(inner_gain(p, GAINS.k_2))
        printed, coded = linearised_loop(p, kappa, g), linearised_loop(p, -kappa, g)
        for M, marker, name in ((printed, "x", "printed"), (coded, "o", "coded")):
            lam = np.linalg.eigvals(M)
            ax.plot(lam.real, lam.imag, marker, color=f"C{s - 1}", mfc="none", ms=8,
                    label=f"set {s}, {name}")
        print(f"| {s} | {p.d_p - p.A_bw:.4g} | {g:.4g} | "
              f"{np.linalg.det(printed):.4g}, {np.trace(printed):.4g} | {eig_text(printed)} | "
              f"{np.linalg.det(coded):.4g}, {np.trace(coded):.4g} | {eig_text(coded)} | "
              f"{band_text(sqrt_band(g, p.tau))} |")
        obs = np.linalg.eigvals(error_matrix(GAINS.theta, p.A, p.B))
        row = [s]
        for controller, M in (("published", printed), ("published-as-coded", coded)):
            lam = kernel_eigenvalues(p, controller)
            expect = np.concatenate([np.linalg.eigvals(M), obs, [0.0, 0.0]])
            row += [eig_text(np.diag(lam)), distance(lam, expect)]
        checks.append(row)
    ax.axvline(0.0, color="0.5", lw=1)
    ax.set_xscale("symlog", linthresh=10.0)
    ax.set(xlabel="Re (1/s)", ylabel="Im (1/s)",
           title="Loop (8), (21) linearised at h = 0: printed (x) and coded (o) sign")
    ax.legend(fontsize="small", ncol=2)
    print()
    print("| set | compiled loop, printed (1/s) | distance | compiled loop, coded (1/s) "
          "| distance |")
    print("|---:|---:|---:|---:|---:|")
    for s, a, da, b, db in checks:
        print(f"| {s} | {a} | {da:.1g} | {b} | {db:.1g} |")
    if args.quick:
        return
    print()
    print("| set | disturbance | g along the coded run, t >= 2 s (1/s) | coded eigenvalues "
          "at min g | at max g | k_1 band at max g (µm) | max \\|e\\| (µm) "
          "| u_dot reversals per s, k_1 = 20; 0 |")
    print("|---:|---|---:|---:|---:|---:|---:|---:|")
    for s, p in pl.TABLE_I.items():
        for d in ("none", "paper"):
            r = pl.simulate(set=s, controller="published-as-coded", disturbance=d, warn=False)
            m = r.t >= 2.0
            g = inner_gain(p, GAINS.k_2, r.h[m], r.u_dot[m])
            lo, hi = float(g.min()), float(g.max())
            r0 = pl.simulate(set=s, controller="published-as-coded", disturbance=d, k_1=0.0,
                             warn=False)
            print(f"| {s} | {d} | {lo:.4g} ... {hi:.4g} | "
                  f"{eig_text(linearised_loop(p, -kappa, lo))} | "
                  f"{eig_text(linearised_loop(p, -kappa, hi))} | "
                  f"{band_text(sqrt_band(hi, p.tau))} | "
                  f"{r.metrics['max_abs_error_um']:.4g} | "
                  f"{reversals(r):.4g}; {reversals(r0):.4g} |")


if __name__ == "__main__":
    main()
    plt.show()
