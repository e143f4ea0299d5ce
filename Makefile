# wingopt — one command to install and run, one to install and test.
PYTHON ?= python3
PIP := $(PYTHON) -m pip
WORKSPACE ?= workspace
# the preset of `make run` and `make profile`
PRESET ?= quick

.PHONY: install run test test-fast test-slow lint bench profile browser xfoil clean

install:
	$(PIP) install -q -e ".[dev]"

# The default study (preset quick, or the study's recorded settings) in $(WORKSPACE);
# `make run PRESET=smoke` for a first look in a minute or two. Stages that are up to date
# are skipped.
run: install
	$(PYTHON) -m wingopt run all $(if $(filter command line environment,$(origin PRESET)),--preset $(PRESET)) --workspace $(WORKSPACE)
	$(PYTHON) -m wingopt status --workspace $(WORKSPACE)
	$(PYTHON) -m wingopt report --workspace $(WORKSPACE)

test: install
	$(PYTHON) -m pytest -q

# The unit tests alone (no study, subprocess, browser, wheel build or external solver;
# marker `integration`, tests/conftest.py): about a minute on 2 cores, for the edit-test loop.
test-fast:
	$(PYTHON) -m pytest -q -m "not slow and not integration"

# The lint .ci/run enforces (rules: [tool.ruff] in pyproject.toml).
lint: install
	$(PYTHON) -m ruff check .

test-slow: install
	$(PYTHON) -m pytest -q -m slow

bench: install
	$(PYTHON) bench/solver_bench.py
	$(PYTHON) bench/solver_speedup.py
	$(PYTHON) bench/dense_floor.py
	$(PYTHON) bench/pipeline_bench.py
	$(PYTHON) bench/train_bench.py
	$(PYTHON) bench/calibrate_bench.py
	$(PYTHON) bench/calibrate_bench.py --uniform
	$(PYTHON) bench/search_bench.py
	$(PYTHON) bench/levers_bench.py
	$(PYTHON) bench/cli_startup.py

# Stage-by-stage wall time, CPU time and peak memory of a whole study in a new, empty
# workspace (PRESET=paper: about 2 h 25 min on 2 cores). Writes bench/results/profile-$(PRESET).json.
profile: install
	$(PYTHON) bench/study_profile.py --preset $(PRESET) --workspace $(WORKSPACE)-profile-$(PRESET)

# Debian's Chromium for the report's page test (tests/test_report_page.py); needs root
# or sudo. Without it that test is skipped and says why.
browser:
	@command -v chromium >/dev/null 2>&1 && echo "chromium: $$(command -v chromium)" || { \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -q && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -q --no-install-recommends chromium; }

# Debian's XFOIL, the reference of the section polars (tests/test_section_polars.py);
# needs root or sudo. Without it that test is skipped and says why.
xfoil:
	@command -v xfoil >/dev/null 2>&1 && echo "xfoil: $$(command -v xfoil)" || { \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -q && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -q --no-install-recommends xfoil; }

clean:
	rm -rf $(WORKSPACE) $(WORKSPACE)-profile-* .pytest_cache build *.egg-info
