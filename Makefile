# Two entry points for a fresh machine (see README.md):
#   make dive   set up a venv, run the paper's dive scenario closed loop over DDS,
#               record it to an MCAP bag, print the summary and write plots (out/)
#   make suite  run every config/scenarios case for every law: table + figures (out/suite)
#   make test   set up the venv and run every test
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
OUT ?= out

.PHONY: setup dive headless suite test typecheck bench clean

$(VENV)/.stamp: requirements.txt requirements-core.txt requirements-test.txt setup.py
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements-test.txt
	$(PY) -m pip install --quiet --no-deps -e .
	touch $@

setup: $(VENV)/.stamp

RUN := $(OUT)/dive-$(shell date +%Y%m%d-%H%M%S)

dive: setup
	$(PY) -m auv_dive_bringup.dive --out $(RUN)
	$(PY) -m auv_dive_sim.scenario_cli --out $(RUN)/headless
	@echo "dive: bag, plots and summary in $(RUN)"

headless: setup
	$(PY) -m auv_dive_sim.scenario_cli --out $(OUT)/headless

suite: setup
	$(PY) -m auv_dive_sim.suite --out $(OUT)/suite

test: setup
	$(PY) -m pytest -q

typecheck: setup
	$(PY) -m mypy

bench: setup
	for f in bench/bench_*.py; do echo "== $$f"; $(PY) $$f || exit 1; done

clean:
	rm -rf $(VENV) $(OUT) build install log
