# Bootstraps a virtual environment from the project's own files, then runs things in it.
VENV ?= .venv
PYTHON ?= python3
PY := $(VENV)/bin/python

.PHONY: install demo test test-all lint typecheck bench explorer explorer-fast clean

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

# The shipped explorer from scratch: distillation, then MaskablePPO fine-tuning, 20,480 steps and then
# resumed to 40,448, as the shipped net was trained (README, "Learned explorers").
# EXPLORER_TORCH_THREADS: torch's threads for the fits and updates (nothing else runs then). The
# weights depend on it: 1 reproduced the shipped nets bit for bit on the machine they were made on, not on a
# later one (README, "Learned explorers") (23 min 10 s on a fresh clone there,
# the install done before; up to about 40 min at a slower hour; 59 min 54 s on a fresh clone of the
# later machine, which reproduced its own nets), 2 trains a different draw of the
# same recipe (its first two commands took 22 min).
EXPLORER_TORCH_THREADS ?= 1
explorer: install
	$(PY) -m train --algo distill --n-jobs 2 --torch-threads $(EXPLORER_TORCH_THREADS) --out runs/distill
	$(PY) -m train.finetune --init runs/distill/policy.pt --out runs/finetune --torch-threads $(EXPLORER_TORCH_THREADS)
	$(PY) -m train.finetune --init runs/distill/policy.pt --out runs/finetune --torch-threads $(EXPLORER_TORCH_THREADS) \
		--timesteps 40000 --resume

# A from-scratch explorer by another recipe than the shipped nets' (train/hyperparams/distill_more_data.yml:
# twice the states per round, training shapes scanned by the height field; two torch threads; no
# fine-tuning): three draws (seeds 0, 1 and 2), the one of the lowest validation score shipped as
# runs/distill_fast/policy.pt (20.5 minutes on a fresh clone here, the install included, when the
# machine was quick; about 28 min 40 s when it was slower; each seed 6 to 9 minutes, so EXPLORER_SEEDS="0 1"
# takes the better of two in less). README, "Learned explorers".
EXPLORER_SEEDS ?= 0 1 2
explorer-fast: install
	$(PY) -m train.best_of_seeds --config train/hyperparams/distill_more_data.yml --seeds $(EXPLORER_SEEDS) \
		--n-jobs 2 --torch-threads 2 --out runs/distill_fast

clean:
	rm -rf $(VENV) results runs
