"""The CPU model numba tunes piezoloop's kernels for (``_jit._choose_cpu_model``).

piezoloop asks LLVM for its ``generic`` scheduling model with the host's instruction set
(docs/performance.md, "The CPU model LLVM tunes for"): a user's ``NUMBA_CPU_NAME`` wins,
``PIEZOLOOP_NUMBA_CPU=host`` keeps numba's default, and a CPU target numba built before
piezoloop's import is left as it is. The model changes the speed, never the numbers:
the slow case runs Section V's loop compiled both ways and compares the bits.
"""

import json
import os
import subprocess
import sys

import pytest

from piezoloop import _jit


def _clean_env(**extra):
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "PIEZOLOOP_NUMBA_CPU")}
    env.update(extra)
    return env


def test_the_user_s_numba_cpu_name_wins():
    env = {"NUMBA_CPU_NAME": "x86-64-v2", "PIEZOLOOP_NUMBA_CPU": "generic"}
    assert _jit._choose_cpu_model(env, built=False) == "x86-64-v2"
    assert env["NUMBA_CPU_NAME"] == "x86-64-v2"


def test_host_keeps_numba_s_default_and_a_built_target_is_left_alone():
    env = {"PIEZOLOOP_NUMBA_CPU": "host"}
    assert _jit._choose_cpu_model(env, built=False) is None
    assert "NUMBA_CPU_NAME" not in env
    env = {}
    assert _jit._choose_cpu_model(env, built=True) is None  # numba compiled first
    assert "NUMBA_CPU_NAME" not in env


SNIPPET = """
import json, os
{before}
import piezoloop as pl
from piezoloop import _kernels  # its kernels decorated: numba's CPU target built
from numba.core.registry import cpu_target
y = pl.simulate(set=1, t_end={t_end}).y.tobytes().hex() if {bits} else None
print(json.dumps({{"env": os.environ.get("NUMBA_CPU_NAME"),
                  "model": cpu_target.target_context.codegen().magic_tuple()[1], "y": y}}))
"""


def _run(tmp_path, name, before="", t_end=2.0, bits=False, **env):
    out = subprocess.run(
        [sys.executable, "-c", SNIPPET.format(before=before, t_end=t_end, bits=bits)],
        env=_clean_env(NUMBA_CACHE_DIR=str(tmp_path / name), **env),
        capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_kernels_compile_for_the_generic_model_by_default(tmp_path):
    got = _run(tmp_path, "default")
    assert got["env"] == "generic" and got["model"] == "generic"


def test_numba_compiling_first_keeps_the_host_model(tmp_path):
    before = "import numba\n@numba.njit\ndef f(x): return x\nf(1)"
    got = _run(tmp_path, "first", before=before)
    assert got["env"] is None and got["model"] not in ("generic", "")


@pytest.mark.slow
def test_the_model_changes_no_bit_of_section_v(tmp_path):
    generic = _run(tmp_path, "generic", bits=True)
    host = _run(tmp_path, "host", bits=True, PIEZOLOOP_NUMBA_CPU="host")
    assert generic["model"] == "generic" and host["model"] != "generic"
    assert generic["y"] == host["y"]
