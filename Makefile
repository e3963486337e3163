# Set-up, build and checks for mr_adaptive_control. The repository root is the ROS 2 package.
# Everything runs with the venv's python by absolute path: nothing here needs `source`.
#
#   make venv    create .venv (Python 3.11) and install requirements.txt; a no-op when up to date
#   make build   colcon build into ./build ./install ./log; a no-op when no input changed
#   make test    venv + build, then pytest over test/ (slow tests included)
#   make lint    the ament flake8 and pep257 tests only
#   make demo    venv + build, then `python -m mr_adaptive_control demo`   (ARGS=... passes on)
#   make bench   venv + build, then `python -m mr_adaptive_control bench`  (ARGS=... passes on;
#                no machine setting changes unless ARGS=--tune-host)
#   make bags    venv + build, then regenerate the example bags in bags/ (through the graph)
#   make clean   remove build/ install/ log/ and caches (never the venv)

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := build
.DELETE_ON_ERROR:

PACKAGE := mr_adaptive_control
VENV ?= $(CURDIR)/.venv
override VENV := $(abspath $(VENV))
PY := $(VENV)/bin/python
VENV_STAMP := $(VENV)/.$(PACKAGE)-requirements.stamp
# The interpreter that creates the venv: the ROS 2 Jazzy wheels are cp311, so it must be 3.11.
PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3 2>/dev/null)

INSTALL_PREFIX := $(CURDIR)/install/$(PACKAGE)
BUILD_STAMP := $(CURDIR)/install/.$(PACKAGE)-build.stamp
# Everything colcon build reads; directories too, so adding or removing a file rebuilds.
BUILD_INPUTS := setup.py setup.cfg package.xml colcon.pkg resource/$(PACKAGE) \
	$(shell find $(PACKAGE) config hook -name __pycache__ -prune -o -print 2>/dev/null)

COLCON := PATH="$(VENV)/bin:$$PATH" "$(VENV)/bin/colcon" --log-base "$(CURDIR)/log"
COLCON_BUILD_ARGS ?=
PYTEST_ARGS ?=
ARGS ?=

# What `source install/setup.bash` (with the package's PATH hook) would give, spelled out.
RUN_ENV = AMENT_PREFIX_PATH="$(INSTALL_PREFIX):$(VENV)$${AMENT_PREFIX_PATH:+:$$AMENT_PREFIX_PATH}" \
	PYTHONPATH="$(INSTALL_PREFIX)/lib/python3.11/site-packages$${PYTHONPATH:+:$$PYTHONPATH}" \
	PATH="$(INSTALL_PREFIX)/lib/$(PACKAGE):$(VENV)/bin:$$PATH" \
	PYTHONUNBUFFERED=1
# ROS_DOMAIN_ID: tests always get one of their own per run, demo and bench keep the caller's
# if set; in 1..101 because Fast DDS ports of domains >= 102 fall into Linux's ephemeral port
# range. Discovery stays on this host.
TEST_ROS = ROS_DOMAIN_ID="$$(( $$$$ % 101 + 1 ))" ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
USER_ROS = ROS_DOMAIN_ID="$${ROS_DOMAIN_ID:-$$(( $$$$ % 101 + 1 ))}" \
	ROS_AUTOMATIC_DISCOVERY_RANGE="$${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"

.PHONY: venv setup set-up build test lint demo bench bags clean help

help:
	@sed -n '3,13s/^# \{0,1\}//p' $(firstword $(MAKEFILE_LIST))

venv setup set-up: $(VENV_STAMP)

$(VENV_STAMP): requirements.txt
	@if [ ! -x "$(PY)" ]; then \
	  if [ -z "$(PYTHON)" ]; then \
	    echo "error: no python3.11 or python3 on PATH (the ROS 2 Jazzy wheels need Python 3.11)" >&2; \
	    exit 1; \
	  fi; \
	  ver=$$("$(PYTHON)" -c 'import sys; print("%d.%d" % sys.version_info[:2])'); \
	  if [ "$$ver" != 3.11 ]; then \
	    echo "error: $(PYTHON) is Python $$ver, but the ROS 2 Jazzy wheels are cp311: install Python 3.11 or run make PYTHON=/path/to/python3.11" >&2; \
	    exit 1; \
	  fi; \
	  echo "creating $(VENV) with $(PYTHON) (Python $$ver)"; \
	  "$(PYTHON)" -m venv "$(VENV)"; \
	fi
	@ver=$$("$(PY)" -c 'import sys; print("%d.%d" % sys.version_info[:2])'); \
	if [ "$$ver" != 3.11 ]; then \
	  echo "error: $(VENV) has Python $$ver, but the ROS 2 Jazzy wheels are cp311: remove it and re-run make venv with Python 3.11" >&2; \
	  exit 1; \
	fi
	"$(PY)" -m pip install --disable-pip-version-check --progress-bar off -r requirements.txt
	@touch "$@"

build: $(BUILD_STAMP)

$(BUILD_STAMP): $(VENV_STAMP) $(BUILD_INPUTS)
	cd "$(CURDIR)" && $(COLCON) build --base-paths . --build-base build --install-base install \
	  --event-handlers desktop_notification- terminal_title- $(COLCON_BUILD_ARGS)
	@test -x "$(INSTALL_PREFIX)/lib/$(PACKAGE)/mrac" || \
	  { echo "error: colcon build did not install lib/$(PACKAGE)/mrac" >&2; exit 1; }
	@touch "$@"

test: build
	cd "$(CURDIR)" && $(RUN_ENV) $(TEST_ROS) "$(PY)" -m pytest $(PYTEST_ARGS)

lint: $(VENV_STAMP)
	cd "$(CURDIR)" && "$(PY)" -m pytest test/test_flake8.py test/test_pep257.py $(PYTEST_ARGS)

demo: build
	cd "$(CURDIR)" && $(RUN_ENV) $(USER_ROS) "$(PY)" -m $(PACKAGE) demo $(ARGS)

bench: build
	cd "$(CURDIR)" && $(RUN_ENV) $(USER_ROS) "$(PY)" -m $(PACKAGE) bench $(ARGS)

bags: build
	cd "$(CURDIR)" && $(RUN_ENV) $(USER_ROS) "$(PY)" -m $(PACKAGE) bags regenerate $(ARGS)

clean:
	rm -rf build install log .pytest_cache .hypothesis $(PACKAGE).egg-info
	find . -path ./.venv -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +
