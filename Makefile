# Development entry points.  On a fresh machine with Python >= 3.11, `make demo` and `make test`
# are all the set-up: the first use creates .venv and installs the package with its ROS 2 wheels
# (re-installed whenever setup.py, setup.cfg or package.xml change).
#
# No ROS_DOMAIN_ID is set here: test/conftest.py claims a free domain for each pytest run.

SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.hydro_press_control-installed
COLCON_STAMP := $(VENV)/.colcon-installed
PYTEST_ARGS ?= -ra
DEMO_ARGS ?=

# DDS discovery stays on this machine (the ROS 2 default would multicast to the network).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export PIP_DISABLE_PIP_VERSION_CHECK := 1

.PHONY: help venv demo test test-loaded lint bench figures colcon-check clean

help:
	@echo "make demo          run hydro-press-demo (creates .venv on first use)"
	@echo "make lint          ruff check, ruff format --check, mypy (settings in pyproject.toml)"
	@echo "make test          make lint, then pytest over test/"
	@echo "make test-loaded   make test 3 times while 2 CPU-burning processes run (LOADED_ARGS)"
	@echo "make bench         run every script in benchmarks/ (compare_revisions.py by hand)"
	@echo "make figures       regenerate the case-study figures of docs/case_studies.md"
	@echo "make colcon-check  build with colcon into a scratch dir and run a node from there"
	@echo "make clean         remove .venv and caches"

$(STAMP): setup.py setup.cfg package.xml pyproject.toml
	@if [ ! -x "$(BIN)/python" ]; then \
	  $(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
	    || { echo "error: $(PYTHON) is $$($(PYTHON) -V 2>&1); Python >= 3.11 is needed (make PYTHON=python3.11 ...)" >&2; exit 1; }; \
	  echo "creating $(VENV) with $$($(PYTHON) -V 2>&1)"; \
	  $(PYTHON) -m venv "$(VENV)"; \
	fi
	@echo "installing hydro_press_control with its ROS 2 wheels into $(VENV) (about a minute from pip's cache, longer on a first download)"
	"$(BIN)/python" -m pip install --quiet --progress-bar off -e ".[ros,test,study,live]"
	@touch "$@"

venv: $(STAMP)

demo: $(STAMP)
	"$(BIN)/hydro-press-demo" $(DEMO_ARGS)

lint: $(STAMP)
	"$(BIN)/ruff" check .
	"$(BIN)/ruff" format --check .
	"$(BIN)/mypy"

test: lint
	@rc=0; "$(BIN)/python" -m pytest $(PYTEST_ARGS) test/ || rc=$$?; \
	if [ $$rc -eq 5 ]; then \
	  echo "error: pytest collected no tests under test/: the test suite is broken" >&2; \
	fi; \
	exit $$rc

LOADED_ARGS ?= --burners 2 --runs 3

test-loaded: $(STAMP)
	"$(BIN)/python" test/under_load.py $(LOADED_ARGS) -- $(MAKE) --no-print-directory test

bench: $(STAMP)
	@shopt -s nullglob; scripts=(benchmarks/*.py); \
	if [ $${#scripts[@]} -eq 0 ]; then echo "error: no benchmark scripts in benchmarks/" >&2; exit 1; fi; \
	for script in "$${scripts[@]}"; do \
	  case "$$script" in benchmarks/compare_*) continue;; esac; \
	  echo "=== $$script"; "$(BIN)/python" "$$script" || exit $$?; \
	done

figures: $(STAMP)
	for case in mild violent; do \
	  "$(BIN)/hydro-press-sim" --case $$case --governor smooth,nominal,lowpass --params config/paper.yaml --figures docs/figures || exit $$?; \
	done

$(COLCON_STAMP): $(STAMP)
	"$(BIN)/python" -m pip install --quiet --progress-bar off colcon-core colcon-ros
	@touch "$@"

colcon-check: $(COLCON_STAMP)
	PATH="$(abspath $(BIN)):$$PATH" bash .ci/colcon_check

clean:
	rm -rf "$(VENV)" .pytest_cache .ruff_cache .mypy_cache *.egg-info
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
