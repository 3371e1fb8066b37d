"""Files in and out: trajectories (CSV / npz), measurements, TOML and JSON.

Column names carry their units (``y_um``, ``u_V``). Writers go through a
temporary file and ``os.replace`` so that a failed write never leaves a
half-written file where a good one was.
"""

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import tomli_w

from .params import PiezoloopError


def _atomic_write(path, write):
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_columns(columns, path):
    """Write named equal-length columns as ``.csv`` (with header) or ``.npz``."""
    path = Path(path)
    names = list(columns)
    if path.suffix.lower() == ".npz":
        def write(tmp):
            with open(tmp, "wb") as fh:
                np.savez(fh, **{k: np.asarray(v) for k, v in columns.items()})
    elif path.suffix.lower() == ".csv":
        data = np.column_stack([np.asarray(columns[k], dtype=float) for k in names])

        def write(tmp):
            np.savetxt(tmp, data, delimiter=",", header=",".join(names), comments="",
                       fmt="%.17g")
    else:
        raise PiezoloopError(f"{path}: unsupported file type {path.suffix}; use .csv or .npz")
    _atomic_write(path, write)


def save_result(result, path):
    """Write a :class:`~piezoloop.simulate.Result` trajectory to ``path``."""
    save_columns(result.columns(), path)


def save_json(obj, path):
    text = json.dumps(obj, indent=2, allow_nan=False)

    def write(tmp):
        Path(tmp).write_text(text + "\n")
    _atomic_write(path, write)


def save_text(text, path):
    def write(tmp):
        Path(tmp).write_text(text)
    _atomic_write(path, write)


def save_toml(obj, path):
    """Write a dict as TOML (floats written in full precision)."""
    def write(tmp):
        with open(tmp, "wb") as fh:
            tomli_w.dump(obj, fh)
    _atomic_write(path, write)


DEFAULT_COLUMNS = {"t": "t", "u": "u", "y": "y"}


def read_measurement(path, columns=None):
    """Read measured ``(t, u, y)`` (s, V, µm) from a CSV with a header or an npz.

    Parameters
    ----------
    path : str or Path
    columns : dict, optional
        Maps ``t``, ``u``, ``y`` to the file's column names.

    Returns
    -------
    t, u, y : ndarray

    Raises
    ------
    PiezoloopError
        Unreadable file, missing column, non-finite value.
    """
    path = Path(path)
    cols = dict(DEFAULT_COLUMNS)
    if columns:
        unknown = sorted(set(columns) - set(cols))
        if unknown:
            raise PiezoloopError(f"--columns: unknown key(s) {', '.join(unknown)}; use t, u, y")
        cols.update(columns)
    if not path.exists():
        raise PiezoloopError(f"data file not found: {path}")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as npz:
                available = list(npz.files)
                data = {k: np.asarray(npz[v], dtype=float) for k, v in cols.items()
                        if v in available}
        elif suffix in (".csv", ".txt"):
            with open(path) as fh:
                header = fh.readline().strip()
            available = [h.strip() for h in header.split(",")]
            if not header or all(_is_number(h) for h in available):
                raise PiezoloopError(f"{path}: first line must be a header naming the columns")
            raw = np.genfromtxt(path, delimiter=",", skip_header=1, dtype=float,
                                invalid_raise=True)
            raw = np.atleast_2d(raw)
            if raw.shape[1] != len(available):
                raise PiezoloopError(f"{path}: {raw.shape[1]} values per row but "
                                     f"{len(available)} header names")
            data = {k: raw[:, available.index(v)] for k, v in cols.items() if v in available}
        else:
            raise PiezoloopError(f"{path}: unsupported file type {suffix or '(none)'}; "
                                 "use .csv or .npz")
    except PiezoloopError:
        raise
    except (OSError, ValueError) as exc:
        raise PiezoloopError(f"cannot read {path}: {str(exc).splitlines()[0]}") from None
    missing = [f"{cols[k]!r} (for {k})" for k in ("t", "u", "y") if k not in data]
    if missing:
        raise PiezoloopError(f"{path}: missing column(s) {', '.join(missing)}; "
                             f"found {', '.join(map(str, available))}")
    for k in ("t", "u", "y"):
        bad = ~np.isfinite(data[k])
        if bad.any():
            raise PiezoloopError(f"{path}: column {cols[k]!r} has {int(bad.sum())} non-finite "
                                 f"value(s), first at row {int(np.argmax(bad)) + 1}")
    return data["t"], data["u"], data["y"]


def _is_number(text):
    try:
        float(text)
    except ValueError:
        return False
    return True
