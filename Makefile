# gradnav: `make demo` and `make test` set themselves up (virtual environment, plugin
# build) on a fresh machine; everything else is a convenience.

PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
# Reinstall whenever a packaged source changes: tests run against the installed
# package (plugin, entry points and package data included), as a user would.
SOURCES := $(shell git ls-files 'gradnav/*' 'testbed/*' pyproject.toml setup.py 2>/dev/null)
STAMP  := $(VENV)/.installed
REPORT ?= reports/demo-$(shell date +%Y%m%d-%H%M%S)

.PHONY: install demo test lint bench paper-table budget clean

install: $(STAMP)

$(STAMP): $(SOURCES)
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	@# A stale build/ would package files of an older tree (setuptools reuses it).
	rm -rf build
	$(BIN)/python -m pip install --quiet ".[test]"
	@# Upgrading a venv from the monolithic mujoco 3.x deletes mujoco-core's files.
	@$(BIN)/python -c "import mujoco" 2>/dev/null || $(BIN)/python -m pip install --quiet \
		--force-reinstall --no-deps $$($(BIN)/python -m pip list --format=freeze | \
		grep -E '^mujoco(-core|-studio)?==')
	@touch $@

demo: $(STAMP)
	$(BIN)/testbed hil models/paper1993.xml --report $(REPORT)

# pytest runs from its own entry point (not `python -m`) so that the package under
# test is the installed one, not the source tree. Two passes: everything that runs on
# this machine alone, spread over its cores (pytest-xdist, a file per worker so that
# module fixtures are built once); then the real-time SocketCAN tests (on this kernel's
# vcan0, or in the user-mode Linux guest) with the machine to themselves, as their
# pacing needs. Either pass failing, or collecting nothing (exit 5), fails the target.
test: $(STAMP)
	$(BIN)/pytest -n auto --dist loadfile -m "not socketcan and not guest"
	$(BIN)/pytest -m "socketcan or guest"

lint: $(STAMP)
	$(BIN)/ruff check gradnav testbed tests benchmarks

bench: $(STAMP)
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

# The paper's results table as distributions: a Dask campaign of 100 seeds per case
# (resumable: the runs are stored under reports/paper-table/).
paper-table: $(STAMP)
	$(BIN)/python benchmarks/paper_table.py --seeds 100 --out reports/paper-table \
		--json reports/paper-table.json

# The newtonmeter error budget: each error source over decades, 10 seeds per dose, and
# the dose at which the median error reaches 1" / 1' (a Dask campaign per source).
budget: $(STAMP)
	$(BIN)/python benchmarks/budget.py --seeds 10 --out reports/budget --json reports/budget.json

clean:
	rm -rf $(VENV) build *.egg-info reports
