# biofish_pin: two commands do everything on a fresh machine.
#   make reproduce   the paper reproduction (Table III, Figs 2-6) into results/
#   make test        ruff (lint + format check), mypy and the whole pytest suite
VENV   ?= .venv
PYTHON ?= python3
PY     := $(VENV)/bin/python
PYTEST_ARGS ?= -n 2 --dist worksteal --durations=15

.PHONY: install test lint reproduce bench docs clean

install: $(VENV)/.installed

# The build requirements (pyproject.toml's [build-system]) go into the venv first and the
# package builds without isolation, so its CMake build folder (build/<wheel tag>) stays valid:
# a rebuild after a change compiles only what changed, and the packaging test builds its wheel
# from the same objects.
$(VENV)/.installed: pyproject.toml cpp/CMakeLists.txt $(wildcard cpp/*.cpp cpp/*.hpp)
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -c "import subprocess, sys, tomllib; reqs = tomllib.load(open('pyproject.toml', 'rb'))['build-system']['requires']; subprocess.run([sys.executable, '-m', 'pip', 'install', '--quiet', *reqs], check=True)"
	$(PY) -m pip install --quiet --no-build-isolation -e '.[dev]'
	touch $@

lint: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

test: lint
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
