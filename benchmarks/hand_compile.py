"""Where the cold compile of the digital hand's kernel goes, and who compiles it under xdist.

Two measurements (issue 16), both from an empty numba cache:

``passes``: a child process runs a realistic ``grasp(t_end=0.01)`` and attributes, by the
thread's CPU time, every numba compiler pass (numba's ``numba:run_pass`` events) and the
time under numba's LLVM lock (``numba:llvm_lock``: the LLVM optimisation and code generation)
to the function being compiled, nested compilations subtracted (as ``tests/conftest.py``
does for whole compilations). It prints, for ``integrate_hand_digital`` and, to compare, the
digital law's ``_controller_step`` it calls, the passes that cost most and the LLVM share::

    PYTHONPATH=src python benchmarks/hand_compile.py passes

``xdist FILE...``: the test files, cold, in two pytest-xdist workers, once with ``--dist
loadfile`` (``make test``'s) and once with ``--dist loadgroup`` where the files named by
``--group`` share one ``xdist_group`` and every other file is a group of its own (the same
as loadfile for them), each with ``PIEZOLOOP_COMPILE_LOG``: the wall time, the number of
compilations of ``integrate_hand_digital`` and their seconds, and all compilations'
seconds. Both runs in this one invocation, so the two are measured under the same load
(printed)::

    PYTHONPATH=src python benchmarks/hand_compile.py xdist tests/test_hand.py ... -k realistic
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "src"
KERNELS = ("integrate_hand_digital", "_controller_step")

CHILD = r"""
import json, sys, threading, time
from numba.core import event

own_compile, passes, stack = {}, {}, []   # stack: [function, t0, nested]
def now():
    return time.thread_time()

class Compile(event.Listener):
    def on_start(self, ev):
        d = ev.data.get("dispatcher")
        f = getattr(d, "py_func", None)
        stack.append([f.__qualname__ if f is not None else repr(d), now(), 0.0])
    def on_end(self, ev):
        name, t0, nested = stack.pop()
        spent = now() - t0
        if stack:
            stack[-1][2] += spent
        own_compile[name] = own_compile.get(name, 0.0) + spent - nested

# a pass (or the LLVM lock) is charged to the function on top of the compile stack, less
# the compilations nested in it (type inference compiles the callees)
open_ = []
def opener(kind):
    class L(event.Listener):
        def on_start(self, ev):
            label = ev.data["name"].split(" [")[0] if kind == "pass" else "LLVM (llvm_lock)"
            top = stack[-1] if stack else None
            # a pass inside a pass of the same compilation (IR inlining runs the callee's
            # pipeline) is part of the outer one: not counted again
            inner = kind == "pass" and any(o[1] is top and not o[0].startswith("LLVM")
                                           for o in open_)
            open_.append((label, None if inner else top, now(), top[2] if top else 0.0))
        def on_end(self, ev):
            label, top, t0, nested0 = open_.pop()
            if top is None:
                return
            spent = now() - t0 - (top[2] - nested0)
            key = (top[0], label)
            passes[key] = passes.get(key, 0.0) + spent
    return L()

event.register("numba:compile", Compile())
event.register("numba:run_pass", opener("pass"))
event.register("numba:llvm_lock", opener("llvm"))
import piezoloop.hand as H
t0 = time.process_time()
H.grasp(condition="realistic", t_end=0.01)
cpu = time.process_time() - t0
out = {"own": own_compile, "cpu": cpu,
       "passes": [[f, p, s] for (f, p), s in passes.items()]}
print("JSON" + json.dumps(out))
"""


def passes_main(top):
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(SRC))
        got = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True,
                             text=True, check=True)
    data = json.loads(got.stdout.split("JSON", 1)[1])
    print(f"load average {os.getloadavg()[0]:.1f}; child CPU {data['cpu']:.1f} s; "
          f"all compilations {sum(data['own'].values()):.1f} s (thread CPU, own)")
    for kernel in KERNELS:
        got = [(s, p) for f, p, s in data["passes"] if f == kernel]
        llvm = sum(s for s, p in got if p.startswith("LLVM"))
        rows = sorted(((s, p) for s, p in got if not p.startswith("LLVM")), reverse=True)
        total = data["own"].get(kernel, 0.0)
        print(f"\n{kernel}: {total:.2f} s own compile time")
        print("| pass | s | share |")
        print("|---|---:|---:|")
        shown = 0.0
        for s, p in rows[:top]:
            shown += s
            print(f"| {p} | {s:.2f} | {s / total:.0%} |")
        print(f"| the other {max(len(rows) - top, 0)} passes | {sum(s for s, _ in rows[top:]):.2f}"
              f" | |")
        print(f"| outside any pass | {total - sum(s for s, _ in rows):.2f} | |")
        print(f"| (under the LLVM lock, within the passes: optimisation and code generation) "
              f"| {llvm:.2f} | {llvm / total:.0%} |")


GROUP_PLUGIN = r'''
import os
import pytest

GROUP = set(os.environ["HAND_COMPILE_GROUP"].split(os.pathsep))

def pytest_collection_modifyitems(config, items):
    for item in items:
        path = item.nodeid.split("::")[0]
        name = "hand_digital" if path in GROUP else path
        item.add_marker(pytest.mark.xdist_group(name=name))
'''


def run_pytest(files, dist, group, extra):
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "compile.log"
        (Path(tmp) / "hand_compile_group.py").write_text(GROUP_PLUGIN)
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "cache"),
                   PYTHONPATH=os.pathsep.join([str(SRC), tmp]),
                   PIEZOLOOP_COMPILE_LOG=str(log),
                   HAND_COMPILE_GROUP=os.pathsep.join(group))
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-n", "2",
               "--dist", dist, *files, *extra]
        if dist == "loadgroup":
            cmd[4:4] = ["-p", "hand_compile_group"]
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        res = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        lines = [ln.split("\t") for ln in log.read_text().splitlines()] if log.exists() else []
    tail = [ln for ln in res.stdout.splitlines() if "passed" in ln or "failed" in ln]
    hd = [float(s) for s, name, *_ in lines if name.endswith(".integrate_hand_digital")]
    return dict(wall=wall, load=load, n_hd=len(hd), hd=sum(hd),
                all=sum(float(ln[0]) for ln in lines), rc=res.returncode,
                tail=tail[-1] if tail else res.stdout[-300:])


def xdist_main(files, group, extra):
    group = [os.path.normpath(f) for f in (group or files)]
    rows = {d: run_pytest(files, d, group, extra) for d in ("loadfile", "loadgroup")}
    print("| dist | wall (s) | load before | integrate_hand_digital compilations | their s | "
          "all compilations s | result |")
    print("|---|---:|---:|---:|---:|---:|---|")
    for d, r in rows.items():
        print(f"| {d} | {r['wall']:.1f} | {r['load']:.1f} | {r['n_hd']} | {r['hd']:.1f} | "
              f"{r['all']:.1f} | {r['tail']} |")
    a, b = rows["loadfile"], rows["loadgroup"]
    print(f"\nloadgroup / loadfile: wall {b['wall'] / a['wall']:.3f}, "
          f"compilations {b['all'] / a['all']:.3f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    p = sub.add_parser("passes")
    p.add_argument("--top", type=int, default=8)
    x = sub.add_parser("xdist")
    x.add_argument("files", nargs="+")
    x.add_argument("--group", nargs="*", help="files that share one group (default: all)")
    x.add_argument("-k", dest="k", help="pytest -k expression")
    args = ap.parse_args(argv)
    if args.what == "passes":
        return passes_main(args.top)
    return xdist_main(args.files, args.group, ["-k", args.k] if args.k else [])


if __name__ == "__main__":
    sys.exit(main())
