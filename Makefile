# PoulBot arena. `make demo` and `make test` set up whatever is missing (system packages, .venv, colcon
# build), then run; run again, they redo only what changed.
SHELL := /bin/bash
.DEFAULT_GOAL := help

PACKAGES := poulbot_msgs poulbot_vision poulbot_tracking poulbot_behavior poulbot_monitor poulbot_sim poulbot_audio
VENV_STAMP := .venv/.poulbot-installed
BUILD_STAMP := install/.poulbot-built
PACKAGE_FILES := $(shell find $(PACKAGES) -type f -not -path '*/__pycache__/*' -not -path '*/node_modules/*' -not -path '*/test/*' -not -name '*.pyc' 2>/dev/null)
VENV_INPUTS := requirements.txt requirements-ros.txt constraints.txt src/poulbot/pyproject.toml tools/bootstrap.sh

.PHONY: help setup build demo test bench fuzz clean distclean system-packages

help:
	@echo "make demo    set up if needed, then run a simulated arena experiment (outputs under runs/)"
	@echo "make test    set up if needed, then run every test (unit, graph over DDS, launcher, benchmarks smoke)"
	@echo "make bench   run the benchmarks in full (test/bench/)"
	@echo "make fuzz    run the fuzz suites in full (10000 generated inputs per interface)"
	@echo "make build   set up and colcon-build only; then 'source env.sh' to use the nodes from a shell"
	@echo "make clean   remove build/ install/ log/ (keeps .venv)"

# Cheap (dpkg-query only) and always checked: a package removed since the last run is put back.
system-packages:
	@tools/bootstrap.sh --system-only

$(VENV_STAMP): $(VENV_INPUTS) apt-packages.txt
	tools/bootstrap.sh
	@touch $@

setup: system-packages $(VENV_STAMP)

$(BUILD_STAMP): $(VENV_STAMP) $(PACKAGE_FILES) colcon.meta tools/build.sh cmake/strip_wheel_build_paths.cmake
	tools/build.sh
	@touch $@

build: setup $(BUILD_STAMP)

demo: build
	tools/demo.sh

test: build
	tools/run_tests.sh

bench: build
	tools/run_bench.sh

fuzz: build
	tools/run_fuzz.sh

clean:
	rm -rf build install log

distclean: clean
	rm -rf .venv runs
