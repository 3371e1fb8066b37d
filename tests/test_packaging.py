"""The release: one version, and (with ``build`` installed) a wheel that holds what it runs.

The version lives in ``src/piezoloop/__init__.py`` only; pyproject.toml reads it through
``[tool.setuptools.dynamic]`` and ``piezoloop --version`` prints it.

The distributions are built once per run (a few seconds): ``python -m build`` makes the
sdist and then the wheel *from the sdist*, so the wheel's check also checks that the sdist
is complete (``--sdist --wheel`` would build both from the checkout). ``--no-isolation``
keeps it offline, with the environment's setuptools (>= 77, the test extra). ``twine check
--strict`` and ``check-wheel-contents`` (configured in pyproject.toml, no check skipped) run
on the results. Running the wheel in a fresh virtual environment is too slow for the
suite: ``benchmarks/wheel_smoke.py`` does that.
"""

import ast
import email.parser
import fnmatch
import importlib.metadata
import os
import subprocess
import sys
import tarfile
import tomllib
import zipfile
from pathlib import Path

import pytest

import piezoloop
from piezoloop import citation
from piezoloop.cli import main

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "piezoloop"


def _literal_version():
    """``__version__`` as written in the package's ``__init__.py``, by its syntax tree."""
    tree = ast.parse((PACKAGE / "__init__.py").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and [t.id for t in node.targets] == ["__version__"]:
            return ast.literal_eval(node.value)
    raise AssertionError("no literal __version__ in __init__.py")


# --- one version ----------------------------------------------------------------------------

def test_pyproject_takes_the_version_from_the_package():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert "version" not in project["project"]
    assert "version" in project["project"]["dynamic"]
    dynamic = project["tool"]["setuptools"]["dynamic"]["version"]
    assert dynamic == {"attr": "piezoloop.__version__"}
    assert _literal_version() == piezoloop.__version__


def test_setuptools_reads_the_version_without_importing_the_package():
    """setuptools evaluates the literal statically: no piezoloop, numba or numpy import."""
    code = ("import sys\n"
            "from setuptools.config.expand import read_attr\n"
            "v = read_attr('piezoloop.__version__', package_dir={'': 'src'}, root_dir='.')\n"
            "loaded = sorted(m for m in sys.modules\n"
            "                if m.split('.')[0] in ('piezoloop', 'numba', 'numpy'))\n"
            "print(v, loaded)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert out.stdout.strip() == f"{piezoloop.__version__} []"


def test_version_is_semantic():
    major, minor, patch = piezoloop.__version__.split(".")
    assert all(part.isdigit() for part in (major, minor, patch))


def test_cli_version_prints_the_package_version(capsys):
    assert main(["--version"]) == 0
    out, err = capsys.readouterr()
    assert out == f"piezoloop, version {piezoloop.__version__}\n" and err == ""


# --- the sdist and the wheel ----------------------------------------------------------------

# Never part of a distribution: bytecode, numba's compile cache, hidden and build files.
OMIT = ("*.py[co]", "*.nbi", "*.nbc", ".*")
# What make docs writes into docs/ (MANIFEST.in prunes it; .gitignore ignores it).
SITE_OUTPUTS = ("docs/_build/", "docs/api/", "docs/auto_examples/",
                "docs/sg_execution_times.rst")


def _setuptools_is_recent():
    try:
        major = int(importlib.metadata.version("setuptools").split(".")[0])
    except importlib.metadata.PackageNotFoundError:
        return False
    return major >= 77


@pytest.fixture(scope="module")
def dist(tmp_path_factory):
    """(sdist, wheel) of this checkout, built offline into a temporary folder."""
    pytest.importorskip("build", reason="python -m build is not installed (the test extra)")
    if not _setuptools_is_recent():
        pytest.skip("building offline (--no-isolation) needs setuptools >= 77")
    out = tmp_path_factory.mktemp("dist")
    proc = subprocess.run([sys.executable, "-m", "build", "--no-isolation", "--outdir",
                           str(out), str(ROOT)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (sdist,) = out.glob("*.tar.gz")
    (wheel,) = out.glob("*.whl")
    return sdist, wheel


def _package_tree():
    """Every file of src/piezoloop a distribution must carry, as 'piezoloop/...' names."""
    names = set()
    for path in PACKAGE.rglob("*"):
        rel = path.relative_to(PACKAGE.parent)
        if path.is_dir() or "__pycache__" in rel.parts:
            continue
        if any(fnmatch.fnmatch(path.name, pattern) for pattern in OMIT):
            continue
        names.add(rel.as_posix())
    return names


def test_twine_check_passes(dist):
    proc = subprocess.run([sys.executable, "-m", "twine", "check", "--strict", *map(str, dist)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.count("PASSED") == 2, proc.stdout


def test_check_wheel_contents_passes(dist):
    """Every check, W101/W102 against src/piezoloop ([tool.check-wheel-contents])."""
    proc = subprocess.run([sys.executable, "-m", "check_wheel_contents", "--config",
                           str(ROOT / "pyproject.toml"), str(dist[1])],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.strip().endswith(": OK"), proc.stdout


def test_wheel_holds_every_file_of_the_package_and_nothing_else(dist):
    with zipfile.ZipFile(dist[1]) as whl:
        names = {n for n in whl.namelist() if not n.startswith("piezoloop-")}
    tree = _package_tree()
    assert {"piezoloop/__init__.py", "piezoloop/citation.py", "piezoloop/cli/cite.py",
            "piezoloop/laws/published_as_coded.py", "piezoloop/models/bouc_wen.py"} <= tree
    assert tree - names == set(), "missing from the wheel"
    assert names - tree == set(), "in the wheel but not in src/piezoloop"


def test_wheel_metadata(dist):
    info = f"piezoloop-{piezoloop.__version__}.dist-info"
    with zipfile.ZipFile(dist[1]) as whl:
        meta = email.parser.Parser().parsestr(whl.read(f"{info}/METADATA").decode())
        entry_points = whl.read(f"{info}/entry_points.txt").decode()
        licence = whl.read(f"{info}/licenses/LICENSE").decode()
    assert meta["Name"] == "piezoloop" and meta["Version"] == piezoloop.__version__
    assert meta["License-Expression"] == "BSD-3-Clause" and meta["License-File"] == "LICENSE"
    assert licence == (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert "BSD 3-Clause" in licence and "The piezoloop developers" in licence
    classifiers = meta.get_all("Classifier")
    assert not [c for c in classifiers if c.startswith("License ::")]   # PEP 639
    for needed in ("Programming Language :: Python :: 3.11", "Programming Language :: Python"
                   " :: 3.12", "Programming Language :: Python :: 3.13",
                   "Operating System :: OS Independent", "Topic :: Scientific/Engineering",
                   "Intended Audience :: Science/Research", "Development Status :: 4 - Beta"):
        assert needed in classifiers, needed
    assert meta["Requires-Python"] == ">=3.11"
    assert meta["Author"] == "The piezoloop developers"
    assert meta["Description-Content-Type"] == "text/markdown"
    assert any(u.endswith(citation.REPOSITORY) for u in meta.get_all("Project-URL"))
    assert "piezoloop = piezoloop.cli:main" in entry_points


def test_sdist_holds_the_release_files_tests_and_docs(dist):
    top = f"piezoloop-{piezoloop.__version__}/"
    with tarfile.open(dist[0]) as tar:
        names = {m.name[len(top):] for m in tar.getmembers() if m.isfile()}
    for needed in ("LICENSE", "CHANGELOG.md", "CITATION.cff", "README.md", "pyproject.toml",
                   "MANIFEST.in", "tests/conftest.py", "tests/reference.py",
                   "tests/data/section_v.npz", "tests/data/make_section_v.py",
                   "docs/results.md", "examples/coded_law_linear.py",
                   "benchmarks/wheel_smoke.py",
                   # what the site is built from (make docs)
                   "docs/conf.py", "docs/index.md", "docs/getting-started.md",
                   "docs/_apipages.py", "docs/_gallery.py", "examples/README.txt",
                   "docs/_templates/autosummary/class.rst"):
        assert needed in names, needed
    assert {f"src/{n}" for n in _package_tree()} <= names
    # and nothing make docs generates, whether or not the checkout holds a built site
    generated = [n for n in names if n.startswith(SITE_OUTPUTS) or n in SITE_OUTPUTS]
    assert not generated, generated[:5]
    assert not [n for n in names if any(fnmatch.fnmatch(Path(n).name, p) for p in OMIT[:3])]


def test_the_wheels_own_files_print_the_version_and_the_citation(dist, tmp_path):
    """The wheel's files alone (unpacked, first on the path) answer --version and cite."""
    with zipfile.ZipFile(dist[1]) as whl:
        whl.extractall(tmp_path / "site")
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "site")}
    run = [sys.executable, "-c", "import sys, piezoloop, piezoloop.cli as c; "
           "print(piezoloop.__file__, file=sys.stderr); sys.exit(c.main(sys.argv[1:]))"]
    version = subprocess.run(run + ["--version"], capture_output=True, text=True, env=env,
                             cwd=tmp_path, timeout=120)
    assert version.returncode == 0, version.stderr
    assert version.stdout == f"piezoloop, version {piezoloop.__version__}\n"
    assert version.stderr.startswith(str(tmp_path / "site" / "piezoloop")), version.stderr
    cite = subprocess.run(run + ["cite"], capture_output=True, text=True, env=env, cwd=tmp_path,
                          timeout=120)
    assert cite.returncode == 0, cite.stderr
    assert cite.stdout == citation.bibtex()
