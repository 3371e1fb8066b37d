"""The pages of ``docs/`` name only files and modules that exist.

Issue 16: "no reference to files that do not exist". Every path under ``src/``, ``tests/``,
``docs/``, ``benchmarks/``, ``examples/`` (or ``piezoloop/``, in the package) that a page names
must exist; every backticked file name ``name.py`` must be a file of the repository; every
backticked dotted name whose head is ``pl``, ``piezoloop`` or a module of the package
(``_kernels.integrate_fixed``, ``digital.REALISTIC``, ``cli.common.apply_options``) must
resolve, attribute by attribute. What ``make docs`` generates (``docs/_build``, ``docs/api``,
``docs/auto_examples``) is not in a checkout and is left out.
"""

import importlib
import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "piezoloop"
PAGES = sorted((ROOT / "docs").glob("*.md"))
GENERATED = ("docs/_build", "docs/api", "docs/auto_examples")
"""What make docs writes (and make clean removes)."""

PATH = re.compile(r"(?<![\w./-])((?:src|tests|docs|benchmarks|examples|piezoloop)/[\w./*-]*[\w/*])")
TICKED = re.compile(r"`([^`\n]+)`")
PY_FILE = re.compile(r"^[\w.-]+\.py$")
DOTTED = re.compile(r"^([A-Za-z_]\w*)((?:\.[A-Za-z_]\w*)+)(\(.*\))?$")
FILE_SUFFIXES = (".py", ".md", ".m", ".toml", ".c", ".h", ".in", ".json", ".csv", ".npz",
                 ".txt", ".xml", ".slx", ".cff", ".yml", ".yaml")


def _modules_by_name():
    """Last dotted part -> the package's modules of that name (``mpc`` -> letters.mpc)."""
    names = {"pl": ["piezoloop"], "piezoloop": ["piezoloop"]}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names.setdefault(parts[-1], []).append(".".join(parts))
    return names


MODULES = _modules_by_name()
REPO_FILES = {p.name for base in ("src", "tests", "benchmarks", "examples", "docs")
              for p in (ROOT / base).rglob("*") if p.is_file()}


def _resolves(module_name, attributes):
    try:
        obj = importlib.import_module(module_name)
    except ImportError:
        return False
    for name in attributes:
        if hasattr(obj, name):
            obj = getattr(obj, name)
            continue
        try:   # a submodule not imported by its package
            obj = importlib.import_module(f"{obj.__name__}.{name}")
        except (ImportError, AttributeError, TypeError):
            return False
    return True


def missing_paths(text):
    out = []
    for match in PATH.finditer(text):
        path = match.group(1).rstrip(".")
        rel = "src/" + path if path.startswith("piezoloop/") else path
        if rel.startswith(GENERATED):
            continue
        found = any(ROOT.glob(rel)) if "*" in rel else (ROOT / rel).exists()
        if not found:
            out.append(path)
    return out


def missing_names(text):
    out = []
    for match in TICKED.finditer(text):
        token = match.group(1).strip()
        if PY_FILE.match(token):
            if token not in REPO_FILES:
                out.append(token)
            continue
        dotted = DOTTED.match(token)
        if not dotted or token.endswith(FILE_SUFFIXES) or dotted.group(1) not in MODULES:
            continue
        head, attributes = dotted.group(1), dotted.group(2).strip(".").split(".")
        candidates = list(MODULES[head])
        if head not in ("pl", "piezoloop") and importlib.util.find_spec(head) is not None:
            candidates.append(head)   # a library of the same name (python-control's control)
        if not any(_resolves(m, attributes) for m in candidates):
            out.append(token)
    return out


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_path_a_page_names_exists(page):
    assert missing_paths(page.read_text(encoding="utf-8")) == []


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_module_and_name_a_page_names_exists(page):
    assert missing_names(page.read_text(encoding="utf-8")) == []


def test_the_checks_catch_what_they_are_for():
    """A removed file, a moved module and a renamed attribute are each reported."""
    assert missing_paths("see `src/piezoloop/cli_core.py` and tests/test_gone.py") == [
        "src/piezoloop/cli_core.py", "tests/test_gone.py"]
    assert missing_paths("docs/_build/html/index.html, src/piezoloop/cli/common.py") == []
    assert missing_names("`cli_core.py`, `common.py`, `INTERFACES.py`") == [
        "cli_core.py", "INTERFACES.py"]
    assert missing_names("`digital.REALISTIC`, `digital.NO_SUCH`, `pl.simulate`, "
                         "`cli.common.apply_options`, `r.metrics`, `control.forced_response`"
                         ) == ["digital.NO_SUCH"]
