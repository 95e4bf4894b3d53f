# dia10_avoidance: the two commands a newcomer needs are `make demo` and `make test`.
# Every target sets up .venv first when it is missing or older than the requirement files.

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
REQ_STAMP := $(VENV)/.requirements
STAMP := $(VENV)/.installed
# Executables are discovered from these folders (setup.py): reinstall when one is added.
ENTRY_DIRS := dia10_avoidance/nodes dia10_avoidance/tools
PYTEST_ARGS ?=

.PHONY: setup test demo eval lint bench clean help

help:
	@echo 'make setup   create .venv and install the pinned requirements and this package'
	@echo 'make test    setup, ruff, then the pytest suite'
	@echo 'make demo    setup, then the live simulated cell of Experiment 1 (~20 s), plots in out/demo'
	@echo 'make eval    setup, then the scenario suite under five variants (~15 min), out/eval'
	@echo 'make lint    ruff only'
	@echo 'make bench   run dia10-bench (all suites), JSON on the last line'

setup: $(STAMP)

$(REQ_STAMP): requirements.txt requirements-test.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements-test.txt
	@touch $(REQ_STAMP)

$(STAMP): $(REQ_STAMP) setup.py setup.cfg package.xml $(ENTRY_DIRS)
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	@touch $(STAMP)

lint: $(STAMP)
	$(VENV)/bin/ruff check .

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest $(PYTEST_ARGS)

# The live simulated cell (config/sim_cell.yaml) with a person walking up to the arm
# (scenarios/demo_exp1.yaml): summary on stdout, plots in out/demo. DEMO_ARGS passes options.
DEMO_ARGS ?=
demo: $(STAMP)
	$(VENV)/bin/dia10-demo $(DEMO_ARGS)

# The scenario suite (scenarios/suite) under none / paper / paper_escape / full / full_evade
# (dia10-eval, docs/evaluation.md): the table and four claims on stdout, eval.json,
# each run's result and the figures in out/eval. EVAL_ARGS passes options, for example
# EVAL_ARGS='--scenario s0[1-5]* --variant paper --jobs 1'.
EVAL_ARGS ?=
eval: $(STAMP)
	$(VENV)/bin/dia10-eval --output out/eval $(EVAL_ARGS)

bench: $(STAMP)
	$(VENV)/bin/dia10-bench all

clean:
	rm -rf $(VENV) build install log .pytest_cache *.egg-info
