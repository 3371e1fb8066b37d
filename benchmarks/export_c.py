"""The cost of the exported C step (issue 22's target: within 50 ns a sample on this machine).

Plain script. Each controller kind is exported (``piezoloop.codegen.export_c``),
compiled by ``cc`` at ``-O2 -std=c99 -ffp-contract=off`` (the bit-for-bit build),
at ``-O3 -march=native -ffp-contract=off`` and at ``-O2`` with
``-DPIEZOLOOP_CONST_PARAMS`` (the step reads the read-only table: constants folded; the
same bits, ``tests/test_export_c.py``), and driven over the 10 s realistic
run's sequence (y measured, u applied; 100 001 samples) by a C loop that times
itself (``piezoloop_harness_time_ns``, CLOCK_MONOTONIC; no ctypes call inside). The
baseline, in the same process and on the same sequence: the numba kernel that
``Controller.step`` runs, called from a compiled loop
(``_digital_kernels.controller_steps``; for the baselines the same loop around
``_baseline_kernels._baseline_step``, compiled here). The builds and the baseline are timed in turn within each
repeat (a loaded machine slows them alike); the replay is timed in blocks of ``--block``
samples (2000, 0.1 ms) and each block's best of ``--repeat`` after a warm-up counts, their
sum over the 100 001 samples is the figure (every sample timed, in order: a time slice
another process takes spoils one block of one repeat, where with ``--block 0`` one slice
spoils the whole repeat; at a load average of 9 the whole-run best moved by up to 2x, the
blocks' sum by a few %); the C loop writes each command to an array, as a target writes
its DAC register.
The load average is printed before and after: on the shared 2-core machine the figures
move by 10-50 % with it.

Run: ``.venv/bin/python benchmarks/export_c.py [--repeat 20] [--kinds corrected,pi]``

Against another version's C, in the same run: ``--export-only DIR`` writes each kind's
export to ``DIR/<kind>`` and stops (run it with ``PYTHONPATH`` on the other version's
``src``); ``--against DIR`` (repeatable; ``--also DIR`` for hand-edited copies, timed only)
then compiles those at ``-O2`` too and times them in turn with
the rest, on this version's sequence (a row "-O2, DIR"; the ratio column stays the numba
kernel of this version).

``--icount``: instead of timing, the instructions of one step (inclusive of libm; valgrind's
callgrind over one replay of the sequence, ``benchmarks/c/replay_main.c``) for each build,
with its ratio to the ``--against`` build where there is one, and the mispredicted
conditional branches of a step (callgrind's branch simulation, a model of a predictor, not
this CPU's): figures the other engineers' load does not move.
"""

import argparse
import math
import os
import re
import shutil
import subprocess
import tempfile
import time

import numpy as np
from numba import njit

import piezoloop as pl
from piezoloop import codegen, digital
from piezoloop import _baseline_kernels as BK
from piezoloop import _digital_kernels as DK

R = digital.REALISTIC
TARGET_NS = 50.0


SUITE_NOTCH = "corrected-notch:suite"
"""``corrected-notch`` with the benchmark suite's gains of set 1
(``digital.NOTCH_GAINS_BY_SET[1]``: the disturbance observer (1d) at 60 Hz and the internal
model (3i) on), where the kind's own default (``NOTCH_GAINS``) has both off."""


def _kind_and_gains(kind):
    if kind == SUITE_NOTCH:
        return "corrected-notch", {"gains": digital.NOTCH_GAINS_BY_SET[1]}
    return kind, {}


def sequence(kind):
    kind, gains = _kind_and_gains(kind)
    res = pl.simulate(set=1, controller=kind, t_end=10.0, **gains, **R)
    return res.y_meas.copy(), np.concatenate([[0.0], res.u[:-1]])


def controller(kind):
    kind, options = _kind_and_gains(kind)
    if kind == "corrected-notch":       # the mode the realistic run notches: its first
        options.update(notch_hz=R["modes"][0][0], notch_zeta=R["modes"][0][1])
    return pl.Controller(kind, model=pl.TABLE_I[1], sample_time=R["sample_time"],
                         amplifier=R["amplifier"], delay_samples=R["delay_samples"], **options)


def c_ns(lib, y, ua, block):
    """ns of each block of the replay (the whole run as one block with ``block`` 0)."""
    lib.reset()
    if not block:
        return np.array([lib.time_steps(y, ua)[1]])
    return lib.time_blocks(y, ua, block)[1]


@njit(nogil=True)
def _baseline_steps(cs, cp, y, u_applied, out):
    for i in range(y.shape[0]):
        out[i] = BK._baseline_step(cs, cp, y[i], u_applied[i])


def numba_ns(ctrl, y, ua, out, block):
    """The same for the numba kernel (a Python call a block: about 1 µs of its 100)."""
    loop = DK.controller_steps if ctrl.kind in digital.LAW_KINDS else _baseline_steps
    ctrl.reset()
    block = block or y.size
    ns = []
    for i in range(0, y.size, block):
        t0 = time.perf_counter_ns()
        loop(ctrl.state, ctrl.pack, y[i:i + block], ua[i:i + block], out[i:i + block])
        ns.append(time.perf_counter_ns() - t0)
    return np.array(ns, dtype=float)


REPLAY_MAIN = os.path.join(os.path.dirname(os.path.abspath(__file__)), "c", "replay_main.c")


def instructions_per_step(directory, flags, y, ua, work):
    """(instructions, mispredicted conditional branches) of piezoloop_controller_step per
    call (callgrind with its branch simulation, inclusive of libm)."""
    data = os.path.join(work, "yu.bin")
    np.stack([y, ua], axis=1).astype(np.float64).tofile(data)
    exe = os.path.join(work, "replay")
    subprocess.run(["cc", *flags, "-g", f"-I{directory}", "-o", exe, REPLAY_MAIN,
                    os.path.join(directory, codegen.SOURCE), "-lm"], check=True)
    out = os.path.join(work, "callgrind.out")
    subprocess.run(["valgrind", "--tool=callgrind", "--branch-sim=yes",
                    f"--callgrind-out-file={out}", exe, data], check=True, capture_output=True)
    text = subprocess.run(["callgrind_annotate", "--inclusive=yes", out], check=True,
                          capture_output=True, text=True).stdout
    events = re.search(r"^Events shown:\s+(.*)$", text, re.M).group(1).split()
    line = re.search(r"^(.*):piezoloop_controller_step\b", text, re.M).group(1)
    counts = dict(zip(events, (int(v.replace(",", "")) for v in
                               re.findall(r"([\d,]+)(?:\s+\([\s\d.]+%\))?", line)
                               if v.strip(","))))
    return counts["Ir"] / y.size, counts["Bcm"] / y.size


def _label(directory):
    """A build's row name: the last two parts of its directory (``exports-x/v2``)."""
    parts = os.path.normpath(directory).split(os.sep)
    return "/".join(parts[-2:]) if len(parts) > 2 and parts[-2] != "tmp" else parts[-1]


def icount(args):
    print(f"{'kind':<20} {'build':<26} {'instr/step':>10} {'vs against':>10} "
          f"{'mispredicted/step':>17}")
    for kind in args.kinds.split(","):
        y, ua = sequence(kind)
        with tempfile.TemporaryDirectory() as tmp:
            codegen.export_c(controller(kind), os.path.join(tmp, "this"))
            first = args.against[0] if args.against else None
            name = _label(first or "-")
            other = os.path.join(first or "", kind)
            # (row, export, flags, the row it is compared with)
            builds = [("-O2 (bits)", os.path.join(tmp, "this"), codegen.STRICT_FLAGS,
                       f"-O2, {name}"),
                      ("-O2 const params", os.path.join(tmp, "this"), codegen.CONST_FLAGS,
                       f"-O2 const, {name}")]
            if first:
                builds += [(f"-O2, {name}", other, codegen.STRICT_FLAGS, None),
                           (f"-O2 const, {name}", other, codegen.CONST_FLAGS, None)]
            counts = {}
            for row, directory, flags, _ in builds:
                work = os.path.join(tmp, f"w{len(counts)}")
                os.makedirs(work)
                counts[row] = instructions_per_step(directory, flags, y, ua, work)
            for row, _, _, against in builds:
                ir, bcm = counts[row]
                ref = counts.get(against)
                r = f"{ir / ref[0]:10.2f}" if ref else f"{'-':>10}"
                print(f"{kind:<20} {row:<26} {ir:10.1f} {r} {bcm:17.3f}", flush=True)
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=40)
    ap.add_argument("--kinds", default=",".join(digital.LAW_KINDS + (SUITE_NOTCH,)
                                                + digital.BASELINE_KINDS),
                    help=f"comma-separated controller kinds ({SUITE_NOTCH}: corrected-notch "
                         "with the benchmark suite's gains of set 1, the observer (1d) on)")
    ap.add_argument("--export-only", metavar="DIR", help="write each kind's export to DIR/<kind>")
    ap.add_argument("--against", metavar="DIR", action="append", default=[],
                    help="also time the exports in DIR/<kind> (repeatable; --icount "
                         "compares with the first)")
    ap.add_argument("--also", metavar="DIR", action="append", default=[],
                    help="as --against, for timing only (e.g. hand-edited copies of an "
                         "export in DIR/<kind>)")
    ap.add_argument("--block", type=int, default=2000,
                    help="time the replay in blocks of this many samples and sum each "
                         "block's best over the repeats (0: the whole replay's best)")
    ap.add_argument("--icount", action="store_true",
                    help="count the step's instructions (valgrind) instead of timing")
    args = ap.parse_args(argv)
    if args.icount:
        if shutil.which("valgrind") is None:
            raise SystemExit("error: --icount needs valgrind")
        return icount(args)
    if args.export_only:
        for kind in args.kinds.split(","):
            codegen.export_c(controller(kind), os.path.join(args.export_only, kind))
            print(f"wrote {os.path.join(args.export_only, kind)}")
        return 0
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"{'kind':<20} {'build':<22} {'ns/step':>8} {'numba ns/step':>14} {'ratio':>6}  "
          f"target")
    for kind in args.kinds.split(","):
        y, ua = sequence(kind)
        ctrl = controller(kind)
        has_numba_loop = True
        out = np.empty_like(y)
        numba_ns(ctrl, y[:10], ua[:10], out[:10], 0)                # compile or load
        with tempfile.TemporaryDirectory() as tmp:
            codegen.export_c(ctrl, tmp)
            builds = {name: codegen.compile_c(tmp, flags, build_dir=tmp)
                      for name, flags in (("-O2 (bits)", codegen.STRICT_FLAGS),
                                          ("-O3 -march=native", codegen.NATIVE_FLAGS),
                                          ("-O2 const params", codegen.CONST_FLAGS))}
            for j, directory in enumerate(args.against + args.also):
                other = os.path.join(directory, kind)
                own = os.path.join(tmp, f"against{j}")  # its own library path: not dlopen's
                os.makedirs(own)                         # handle of this version's build
                builds[f"-O2, {_label(directory)}"] = \
                    codegen.compile_c(other, codegen.STRICT_FLAGS, build_dir=own)
            for lib in builds.values():
                lib.steps(y[:1000], ua[:1000])        # warm-up: pages, caches
            best = dict.fromkeys(builds, math.inf)
            base = math.inf if has_numba_loop else None
            for _ in range(args.repeat):          # each block's best over the repeats
                for name, lib in builds.items():
                    best[name] = np.minimum(best[name], c_ns(lib, y, ua, args.block))
                if has_numba_loop:
                    base = np.minimum(base, numba_ns(ctrl, y, ua, out, args.block))
            best = {name: b.sum() / y.size for name, b in best.items()}
            if has_numba_loop:
                base = base.sum() / y.size
            for name, ns in best.items():
                ok = "PASS" if ns <= TARGET_NS else "FAIL"
                b = f"{base:14.1f} {ns / base:6.2f}" if base is not None else f"{'-':>14} {'-':>6}"
                print(f"{kind:<20} {name:<22} {ns:8.1f} {b}  {ok} (<= {TARGET_NS:g} ns)",
                      flush=True)
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
