# The haptic workstation's commands. `make demo` and `make test` set everything up on a fresh
# machine (see README); every target runs inside the built workspace's environment.
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
ROOT := $(abspath $(dir $(lastword $(MAKEFILE_LIST))))
BUILD_BASE ?= $(ROOT)/build
INSTALL_BASE ?= $(ROOT)/install
export HAPTIC_INSTALL_BASE := $(INSTALL_BASE)
ENV := source $(ROOT)/tools/env.sh
PYTEST_ARGS ?=
RESULTS ?= $(ROOT)/results

.PHONY: setup build lint test fuzz bench demo clean

setup:
	@bash $(ROOT)/tools/setup_env.sh

build: setup
	@$(ENV) && colcon --log-base $(BUILD_BASE)/log build --symlink-install \
	  --base-paths $(ROOT)/src --build-base $(BUILD_BASE) --install-base $(INSTALL_BASE) \
	  --event-handlers console_cohesion+ summary+

lint: setup
	@$(ENV) && ruff check $(ROOT)/src $(ROOT)/test && echo "ruff: clean"

test: lint build
	@$(ENV) && python $(ROOT)/tools/run_tests.py $(PYTEST_ARGS)

# Property-based fuzzing at length: 10,000 generated cases per target (`make test` runs a few
# dozen of each); Hypothesis prints the counts per target.
FUZZ_TESTS := $(ROOT)/test/test_fuzz_inputs.py $(ROOT)/test/test_fuzz_nodes.py
fuzz: build
	@$(ENV) && HYPOTHESIS_PROFILE=fuzz python $(ROOT)/tools/run_tests.py $(FUZZ_TESTS) \
	  --hypothesis-show-statistics $(PYTEST_ARGS)

bench: build
	@$(ENV) && python $(ROOT)/tools/bench.py

# haptic_experiment is installed where `ros2 run hil_bridge haptic_experiment` finds it.
demo: build
	@$(ENV) && $(INSTALL_BASE)/hil_bridge/lib/hil_bridge/haptic_experiment demo --out $(RESULTS)

clean:
	rm -rf $(BUILD_BASE) $(INSTALL_BASE) $(ROOT)/log
