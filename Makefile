# gradnav: `make demo` and `make test` set themselves up (virtual environment, plugin
# build) on a fresh machine; everything else is a convenience.

PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
# Reinstall whenever a packaged source changes: tests run against the installed
# package (plugin, entry points and package data included), as a user would.
SOURCES := $(shell git ls-files 'gradnav/*' 'testbed/*' pyproject.toml setup.py 2>/dev/null)
STAMP  := $(VENV)/.installed
# Every version the install resolves, build environment included, is locked here
# (`make lock` refreshes it; `make test-latest` runs the suite on the newest releases).
LOCK   := constraints.txt
REPORT ?= reports/demo-$(shell date +%Y%m%d-%H%M%S)

.PHONY: install demo test test-fast test-latest lock lint bench paper-table budget integrity coverage clean

install: $(STAMP)

$(STAMP): $(SOURCES) $(LOCK)
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@# pip first, at its locked version: --build-constraint (the build environment's
	@# setuptools, wheel and mujoco-core) needs pip >= 25.3; setuptools and wheel too,
	@# so that the environment holds exactly the locked versions (not the ones the
	@# interpreter's venv bundles)
	$(BIN)/python -m pip install --quiet -c $(LOCK) pip setuptools wheel
	@# A stale build/ would package files of an older tree (setuptools reuses it).
	rm -rf build
	$(BIN)/python -m pip install --quiet -c $(LOCK) --build-constraint $(LOCK) ".[test]"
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

# The edit loop: every test not marked slow, socketcan or guest (a few minutes).
test-fast: $(STAMP)
	$(BIN)/pytest -n auto --dist loadfile -m "not slow and not socketcan and not guest"

# Refresh the lock: resolve the newest releases in a scratch environment and write
# every version it installed (pip, setuptools and wheel too) to $(LOCK).
lock:
	rm -rf .venv-lock build
	$(PYTHON) -m venv .venv-lock
	.venv-lock/bin/python -m pip install --quiet --upgrade pip setuptools wheel
	.venv-lock/bin/python -m pip install --quiet ".[test]"
	@{ echo "# gradnav's locked versions: written by 'make lock' on $$(date -u +%Y-%m-%d)"; \
	   echo "# (Python $$(.venv-lock/bin/python -c 'import platform; print(platform.python_version())'))"; \
	   .venv-lock/bin/python -m pip freeze --all --exclude gradnav; } > $(LOCK).new
	mv $(LOCK).new $(LOCK)
	rm -rf .venv-lock
	@echo "wrote $(LOCK); run 'make test' before committing it"

# The suite against the newest releases (nothing locked), in its own environment, so
# that a release that breaks gradnav shows here before it reaches a user's clone.
test-latest:
	rm -rf .venv-latest build
	$(PYTHON) -m venv .venv-latest
	.venv-latest/bin/python -m pip install --quiet --upgrade pip
	.venv-latest/bin/python -m pip install --quiet --upgrade --upgrade-strategy eager ".[test]"
	.venv-latest/bin/python -m pip freeze --exclude gradnav
	.venv-latest/bin/pytest -n auto --dist loadfile -m "not socketcan and not guest"
	.venv-latest/bin/pytest -m "socketcan or guest"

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

# Integrity: every fault kind of testbed/bus/faults.py at two doses x 20 seeds, the
# built-in navigator on the bus, scored live (HMI, share of time per status, recovery);
# a Dask campaign per fault and dose under reports/integrity/ (resumable), the table in
# reports/integrity/table.md.
integrity: $(STAMP)
	$(BIN)/python benchmarks/integrity_campaign.py --seeds 20 --out reports/integrity

# How honest sigma is: 100 seeds of every scenario in models/ and of every case of the
# paper's table, nav.toml as written; the share of runs within 1/2/3 sigma and the NEES
# chi-square test per method, the online navigator included (resumable).
coverage: $(STAMP)
	$(BIN)/python benchmarks/coverage.py --seeds 100 --out reports/coverage \
		--json reports/coverage.json

clean:
	rm -rf $(VENV) .venv-lock .venv-latest build *.egg-info reports
