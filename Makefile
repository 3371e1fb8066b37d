# Interpreter: the first of PY_CANDIDATES that runs, is Python 3.11-3.13 (the
# versions numba and requires-python both support) and can create a venv.
# `make PYTHON=/path/to/python3.x ...` overrides the search.
PY_CANDIDATES := python3.13 python3.12 python3.11 python3
PY_VERSION_OK := import sys, venv, ensurepip; sys.exit(not (3, 11) <= sys.version_info[:2] < (3, 14))
PY_MIN_OK := import sys, venv, ensurepip; sys.exit(not (3, 11) <= sys.version_info[:2])
ifeq ($(origin PYTHON),undefined)
PYTHON_SEARCHED := 1
# Deferred (=): the search runs only when a venv has to be created.
PYTHON = $(firstword $(foreach p,$(PY_CANDIDATES),$(shell $(p) -c '$(PY_VERSION_OK)' >/dev/null 2>&1 && echo $(p))))
endif
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The docs extra on top of the same install: only `make docs` pays for Sphinx.
DOCS_STAMP := $(VENV)/.installed-docs
DOCS_OUT := docs/_build/html

.PHONY: demo test bench docs clean

$(BIN)/python:
ifdef PYTHON_SEARCHED
	@py='$(PYTHON)'; if [ -z "$$py" ]; then \
	  echo "error: no suitable Python: need 3.11, 3.12 or 3.13 with the venv module (tried $(PY_CANDIDATES)); install one or run make PYTHON=/path/to/python3.x" >&2; exit 2; fi
else
	@$(PYTHON) -c '$(PY_MIN_OK)' >/dev/null 2>&1 || { \
	  echo "error: PYTHON=$(PYTHON) is not a working Python >= 3.11 with the venv module" >&2; exit 2; }
	@$(PYTHON) -c '$(PY_VERSION_OK)' >/dev/null 2>&1 || \
	  echo "warning: PYTHON=$(PYTHON) is newer than 3.13, which numba may not support yet" >&2
endif
	@echo "creating $(VENV) with $(PYTHON) ($$($(PYTHON) -c 'import sys; print(sys.version.split()[0])'))"
	$(PYTHON) -m venv $(VENV)

# pip byte-compiles what it installs one file at a time; compileall writes the same files
# on every core (-j 0): 42 against 61 s for the install on this 2-core machine
# (docs/performance.md). Like pip, a file that does not compile is skipped silently.
$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet --no-compile -e '.[test]'
	$(BIN)/python -m compileall -qq -j 0 $(VENV)/lib || true
	@touch $(STAMP)

$(DOCS_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,docs]'
	@touch $(DOCS_STAMP)

demo: $(STAMP)
	$(BIN)/piezoloop reproduce --out results/

# Two workers (pytest-xdist), one test file each at a time (module fixtures computed once;
# the sampled loop's and the hand's files are one group, tests/conftest.py SAMPLED_GROUP):
# the suite is CPU-bound on one core per process, and this machine has two.
# `make test PYTEST_WORKERS=0` runs in one process.
PYTEST_WORKERS ?= 2
test: $(STAMP)
	$(BIN)/python -m pytest -q $(if $(filter 0,$(PYTEST_WORKERS)),,-n $(PYTEST_WORKERS) --dist loadgroup)

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

# The site, warnings as errors; -E reads every page and docstring again (a docstring edit
# shows up), and every example of examples/ runs again (docs/conf.py).
docs: $(DOCS_STAMP)
	$(BIN)/python -m sphinx -b html -E -W --keep-going -q docs $(DOCS_OUT)
	@echo "the site is in $(DOCS_OUT)/index.html"

clean:
	rm -rf $(VENV) results .pytest_cache docs/_build docs/api docs/auto_examples \
	  docs/sg_execution_times.rst
