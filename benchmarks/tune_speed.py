"""The tuner and the loop analysis, this tree against another's, on the same problem.

``tuning.tune`` of Table I set 1 with the realistic modes, creep, sensor and amplifier at
10 kHz and ±20 % corners (what ``piezoloop tune`` runs for an identified stage, and the
fixture of ``tests/test_stage_tuning.py``), one ``analysis.loop`` of the tuned gains, the
baselines' tunings for the same stage (``tuning.baseline_tunings``: ``tune(...,
baselines=True)``), and the loop analysis' operating point alone (best of 10 after a
first call). Each tree runs in its own child processes (``PYTHONPATH`` = its ``src``, its
own numba cache under ``--cache-dir``, warmed by a first round that is not counted), the
trees alternating over ``--rounds`` rounds so that the machine's load moves both alike. Prints
each workload's best time per tree, the ratio new / old, and what each tree found (the
tuned ``p``, the worst corner's Ms, the loop's Ms and gain margin): the same problem at
the same accuracy.

Run: ``.venv/bin/python benchmarks/tune_speed.py --old-src /tmp/old/src``
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

CHILD = r'''
import json, time, warnings
warnings.simplefilter("ignore")
from piezoloop import analysis, digital, tuning
from piezoloop.params import plant_from_set
SET1, R = plant_from_set(1), digital.REALISTIC
out = {}
g = tuning.gains_for(855.5)
analysis.operating_point(SET1, g, 1e-4, 1)
times = []
for _ in range(10):
    t = time.perf_counter()
    analysis.operating_point(SET1, g, 1e-4, 1)
    times.append(time.perf_counter() - t)
out["operating_point"] = min(times)
t = time.perf_counter()
tu = tuning.tune({"params": SET1, "modes": R["modes"], "creep": R["creep"]}, sample_time=1e-4,
                 delay_samples=1, sensor=R["sensor"], amplifier=R["amplifier"], uncertainty=0.2)
out["tune"] = time.perf_counter() - t
t = time.perf_counter()
a = analysis.loop(SET1, tu.gains, 1e-4, 1, R["modes"], creep=R["creep"])
out["loop"] = time.perf_counter() - t
t = time.perf_counter()
base = tuning.baseline_tunings(SET1, 1e-4, 1, R["modes"], R["creep"])
out["baselines"] = time.perf_counter() - t
out["found"] = {"p": tu.p, "worst_corner_ms": tu.margins["worst_corner_peak_sensitivity"],
                "loops": sum(s["loops"] for s in tu.search),
                "loop_ms": a.peak_sensitivity, "loop_gm": a.gain_margin,
                "baseline_crossovers_hz": {k: round(v["margins"]["crossover_hz"], 9)
                                           for k, v in base.items() if "margins" in v}}
print(json.dumps(out))
'''


def child(src, cache):
    env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=str(cache))
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old-src", type=Path, required=True)
    ap.add_argument("--cache-dir", type=Path, default=None)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    root = args.cache_dir or Path(tempfile.mkdtemp(prefix="piezoloop-tune-"))
    trees = {"new": SRC, "old": args.old_src}
    runs = {k: [] for k in trees}
    for rnd in range(args.rounds + 1):
        for k, src in trees.items():
            got = child(src, root / k)
            if rnd:
                runs[k].append(got)
    print(f"{'workload':15s} {'this tree':>10s} {'old tree':>10s} {'new/old':>8s}")
    for name in ("tune", "loop", "baselines", "operating_point"):
        n, o = (min(r[name] for r in runs[k]) for k in ("new", "old"))
        print(f"{name:15s} {n:9.4f}s {o:9.4f}s {n / o:8.2f}")
    for k in trees:
        print(f"found ({k}): {json.dumps(runs[k][-1]['found'])}")


if __name__ == "__main__":
    main()
