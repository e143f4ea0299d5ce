# wingopt — one command to install and run, one to install and test.
PYTHON ?= python3
PIP := $(PYTHON) -m pip
WORKSPACE ?= workspace

.PHONY: install run test test-slow bench clean

install:
	$(PIP) install -q -e ".[dev]"

# The default study (preset quick) in $(WORKSPACE); stages that are up to date are skipped.
run: install
	$(PYTHON) -m wingopt run all --workspace $(WORKSPACE)
	$(PYTHON) -m wingopt status --workspace $(WORKSPACE)

test: install
	$(PYTHON) -m pytest -q

test-slow: install
	$(PYTHON) -m pytest -q -m slow

bench: install
	$(PYTHON) bench/solver_bench.py
	$(PYTHON) bench/pipeline_bench.py
	$(PYTHON) bench/train_bench.py
	$(PYTHON) bench/calibrate_bench.py
	$(PYTHON) bench/calibrate_bench.py --uniform
	$(PYTHON) bench/search_bench.py

clean:
	rm -rf $(WORKSPACE) .pytest_cache build *.egg-info
