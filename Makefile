# wingopt — one command to install and run, one to install and test.
PYTHON ?= python3
PIP := $(PYTHON) -m pip
WORKSPACE ?= workspace

.PHONY: install run test test-slow bench clean

install:
	$(PIP) install -q -e ".[dev]"

# The default study. Until the pipeline stages land (issue: pipeline core), this runs the
# solver on the example wings and writes every output column.
run: install
	$(PYTHON) -m wingopt solve --input examples/cases.csv --output $(WORKSPACE)/example_results.csv
	@echo "results: $(WORKSPACE)/example_results.csv"

test: install
	$(PYTHON) -m pytest -q

test-slow: install
	$(PYTHON) -m pytest -q -m slow

bench: install
	$(PYTHON) bench/solver_bench.py

clean:
	rm -rf $(WORKSPACE) .pytest_cache build *.egg-info
