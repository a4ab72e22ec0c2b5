# hrl-highway: every target creates .venv and installs what is missing by itself.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install train-all test lint bench tensorboard clean-venv video curves eval noise report

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

# torch is pinned to the CPU build that this machine's pip has on disk; without the pin
# a later step would download a multi-GB CUDA build.
# setuptools notes every editable install of a package whose folders are mapped (envs/ is installed
# as hrl_highway/envs) with an "Editable installation." warning that asks nothing of us: it is
# filtered by its message, and any other warning of the build still shows.
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet "torch==2.13.0"
	PYTHONWARNINGS="ignore:Editable installation" $(BIN)/pip install --quiet -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

# stages trained at once (hrl-highway train-all --workers): the left maneuvers, the right ones and the flat baseline
# are three independent chains, and one stage keeps about 1.2 cores busy, so three keep two cores full
WORKERS ?= 3

train-all: $(STAMP)
	$(BIN)/hrl-highway train-all --workers $(WORKERS)

# the suite in pytest-xdist's worker processes, one per core (TEST_WORKERS=0: in this process); the tests'
# torch keeps to one thread (tests/conftest.py)
TEST_WORKERS ?= auto

test: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_WORKERS)

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/hrl-highway bench-env

eval: $(STAMP)
	$(BIN)/hrl-highway eval

noise: $(STAMP)
	$(BIN)/hrl-highway noise

# the reproduction report (report/REPORT.md): evaluations of the shipped policies, figures, curves
report: $(STAMP)
	$(BIN)/hrl-highway report

video: $(STAMP)
	$(BIN)/hrl-highway video

# training curves, 32 learners vs 1 learner (about an hour; finished runs in runs/curves are skipped)
curves: $(STAMP)
	$(BIN)/hrl-highway curves

clean-venv:
	rm -rf $(VENV)

tensorboard: $(STAMP)
	$(BIN)/tensorboard --logdir runs
