# Kapvik arm stack. `make demo` and `make test` set everything up on first use.
SHELL := /bin/bash
VENV ?= .venv
PYTHON := $(VENV)/bin/python
OUT ?= output
# Keep DDS discovery on this host unless the caller says otherwise (docs/deployment.md).
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp
export AMENT_PREFIX_PATH := $(abspath $(VENV))

.PHONY: setup demo test test-fast lint bench bags colcon urdf moveit docs clean distclean

setup:
	@bash tools/setup.sh

demo: setup
	$(VENV)/bin/kapvik describe
	$(VENV)/bin/kapvik sim all --out $(OUT)
	$(VENV)/bin/kapvik plot $(OUT)/bags --out $(OUT)/plots
	$(VENV)/bin/kapvik animate $(OUT)/bags --out $(OUT)/plots

# The suite in parallel (pytest-xdist): a worker per core and one more (the pure tests: one
# per core; tests/conftest.py's pytest_xdist_auto_num_workers), each on a ROS domain of its own;
# the tests that share a fixture of their module on one worker, the longest first
# (tests/conftest.py). TEST_WORKERS=0 runs it in this one process.
TEST_WORKERS ?= auto
PARALLEL = -n $(TEST_WORKERS) --dist loadgroup --no-loadscope-reorder

# The tests, and lint and types beside them (the tests leave a core idle while they wait on
# realtime runs and node processes): lint's lines come as `[lint] ...` when it is through,
# pytest's summary last. CI runs this target through .ci/run.
LINT_RC = $(VENV)/.kapvik/lint.rc
test: setup
	@( $(MAKE) --no-print-directory lint 2>&1 | sed -u 's/^/[lint] /'; \
	   echo $${PIPESTATUS[0]} > $(LINT_RC) ) & \
	$(PYTHON) -m pytest tests $(PARALLEL) --durations=10; tests=$$?; wait; \
	[ "$$(cat $(LINT_RC))" = 0 ] || { echo 'make test: lint failed ([lint] lines above)'; exit 1; }; \
	exit $$tests

# The tests of the pure cores alone (tests/ros_helpers.py PURE_TEST_MODULES), without ROS.
test-fast: setup
	$(PYTHON) -m pytest tests --pure $(PARALLEL)

# Static checks (config in pyproject.toml): ruff on every Python file, mypy on the packages
# (strict on the pure cores), benchmarks/ and tools/.
lint: setup
	$(VENV)/bin/ruff check src tests benchmarks tools
	$(VENV)/bin/mypy

bench:
	@bash tools/setup.sh --bench
	$(PYTHON) tools/bench.py

bags: setup
	$(VENV)/bin/kapvik sim all --seed 1 --lean --out .

# The URDF and the MoveIt 2 configuration (SRDF, controllers, joint limits) from kapvik.yaml.
urdf: setup
	$(PYTHON) -m kapvik_description.urdf --write
	$(PYTHON) -m kapvik_description.moveit_config --write

moveit: setup
	$(PYTHON) -m kapvik_description.moveit_config --write

# The parameter tables of docs/nodes/<node>.md and config/<node>.params.yaml, from the specs.
docs: setup
	$(PYTHON) tools/node_docs.py

colcon: setup
	bash tools/colcon_build.sh

clean:
	rm -rf build install log $(OUT) .pytest_cache

distclean: clean
	rm -rf $(VENV)
