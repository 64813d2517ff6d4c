# biofish_pin: two commands do everything on a fresh machine.
#   make reproduce   the paper reproduction (Table III, Figs 2-6) into results/
#   make test        ruff (lint + format check), mypy and the whole pytest suite
VENV   ?= .venv
PYTHON ?= python3
PY     := $(VENV)/bin/python
PYTEST_ARGS ?= -n 2 --dist worksteal --durations=15
# two jobs: ruff and mypy (which need only the locked tools) run beside the C++ build
MAKEFLAGS += -j2

.PHONY: install lock test lint reproduce bench docs clean FORCE

install: $(VENV)/.installed

# Two stages. $(VENV)/.locked: a new environment holding exactly requirements.lock (every
# package at its locked version, each file checked against its hash); it is made anew whenever
# the lock changes, so nothing from an older install survives. pip installs the locked uv
# (hash-checked), and uv installs the whole lock: the same set as pip would, in a tenth of the
# time (parallel downloads), byte-compiled as pip does (so the tests' first imports do not). $(VENV)/.installed: the package
# itself, built without isolation from the locked build requirements, so its CMake build
# folder (build/<wheel tag>) stays valid: a change to cpp/ recompiles only what changed, and
# the packaging test builds its wheel from the same objects.
$(VENV)/.locked: requirements.lock
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	$(PYTHON) scripts/lock.py --entry uv > $(VENV)/uv-requirement.txt
	$(PY) -m pip install --quiet --require-hashes --no-deps -r $(VENV)/uv-requirement.txt
	$(VENV)/bin/uv pip sync --quiet --require-hashes --compile-bytecode --python $(PY) requirements.lock
	$(VENV)/bin/uv pip check --quiet --python $(PY)
	touch $@

# The editable install maps each module of the package to its file, so a moved or removed
# module needs a reinstall (the C++ objects are reused): .modules holds the module list and
# changes only when it does.
$(VENV)/.modules: FORCE | $(VENV)/.locked
	@find biofish_pin -name '*.py' -not -path '*/__pycache__/*' | LC_ALL=C sort > $@.new
	@if cmp -s $@.new $@; then rm -f $@.new; else mv $@.new $@; fi

$(VENV)/.installed: $(VENV)/.locked $(VENV)/.modules pyproject.toml cpp/CMakeLists.txt $(wildcard cpp/*.cpp cpp/*.hpp)
	$(PY) -m pip install --quiet --no-build-isolation --no-deps -e .
	touch $@

# regenerate requirements.lock from pyproject.toml on purpose (docs/testing.md):
#   make lock                          keep every locked version that still fits
#   make lock LOCK_ARGS=--upgrade      move everything to the newest release
#   make lock LOCK_ARGS="--upgrade-package mypy"
lock: install
	$(PY) scripts/lock.py $(LOCK_ARGS)

lint: $(VENV)/.locked
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

test: lint install
	$(VENV)/bin/pytest $(PYTEST_ARGS)

reproduce: install
	$(VENV)/bin/biofish reproduce --out results

bench: install
	$(VENV)/bin/biofish bench

# the documentation site, offline, warnings as errors (tests/test_docs.py builds it too)
docs: install
	$(VENV)/bin/sphinx-build -W --keep-going -b html docs docs/_build/html

clean:
	rm -rf $(VENV) results .pytest_cache docs/_build
