# Bootstraps a virtual environment from the project's own files, then runs things in it.
VENV ?= .venv
PYTHON ?= python3
PY := $(VENV)/bin/python

.PHONY: install demo test test-all lint typecheck bench clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $@

install: $(VENV)/.installed

demo: install
	$(VENV)/bin/tactile-explore demo

test: install
	$(PY) -m pytest -q

test-all: install
	$(PY) -m pytest -q -m ""

lint: install
	$(VENV)/bin/ruff check . && $(VENV)/bin/ruff format --check . && $(VENV)/bin/mypy

# mypy reads its packages and settings from pyproject.toml ([tool.mypy]).
typecheck: install
	$(VENV)/bin/mypy

bench: install
	$(PY) benchmarks/bench_env.py

clean:
	rm -rf $(VENV) results runs
