"""Section V bit for bit: every run of ``piezoloop reproduce`` against pinned data.

``tests/data/section_v.npz`` was made by ``tests/data/make_section_v.py`` on the
commit before the block refactor; a refactor that changes one bit of any
recorded sample of the 16 closed loops or the open loops fails here.
Whether such a change is still right is what ``tests/test_section_v_reference.py``
says: the same 16 loops against ``tests/reference.py``'s, within rounding.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parent / "data"
sys.path.insert(0, str(DATA))

import make_section_v as M  # noqa: E402


@pytest.fixture(scope="module")
def pinned():
    with np.load(DATA / "section_v.npz") as f:
        return {k: f[k] for k in f.files}


def _check(key, r, pinned):
    assert r.t.size == int(pinned[key + "/n"])
    assert np.array_equal(M.rows(r), pinned[key + "/rows"], equal_nan=True), key
    assert M.digest(r) == str(pinned[key + "/sha256"]), key


def test_closed_loops_of_section_v_keep_their_bits(pinned):
    n = 0
    for key, r in M.closed_loop_runs():
        _check(key, r, pinned)
        n += 1
    assert n == 16


def test_open_loops_of_section_v_keep_their_bits(pinned):
    amps = M.open_loop_amplitudes()
    for s, a in amps.items():
        assert a == float(pinned[f"open/{s}/amplitude"])
    for key, r in M.open_loop_runs(amps):
        _check(key, r, pinned)
