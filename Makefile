# The two commands a user needs: `make demo` (main job) and `make test` (all tests).
PYTHON ?= python3.11
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(VENV)/bin/pip
STAMP  := $(VENV)/.deps-stamp
OUT    ?= out

.PHONY: demo test test-long build lint format cpp-test py-test bench results results-course clean ros-msgs

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q $$($(PY) -c "import tomllib; print(' '.join(tomllib.load(open('pyproject.toml','rb'))['build-system']['requires']))")
	$(PIP) install -q $$($(PY) -c "import tomllib; d=tomllib.load(open('pyproject.toml','rb'))['project']; print(' '.join(d['dependencies'] + d['optional-dependencies']['dev']))")
	touch $(STAMP)

# Editable install; the C++ build (incremental, in build/py) includes the GoogleTest binary.
build: $(STAMP)
	$(PIP) install -q --no-build-isolation --no-deps -Cbuild-dir=build/py \
	  -Ccmake.define.PRONGHORN_BUILD_TESTS=ON -e .

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests bench
	$(VENV)/bin/ruff format --check src tests bench
	PYTHONPATH=src $(VENV)/bin/lint-imports
	$(VENV)/bin/clang-format --dry-run --Werror cpp/include/pronghorn/*.hpp cpp/src/*.cpp cpp/bindings/*.cpp cpp/tests/*.cpp

format: $(STAMP)
	$(VENV)/bin/ruff check --fix src tests bench
	$(VENV)/bin/ruff format src tests bench
	$(VENV)/bin/clang-format -i cpp/include/pronghorn/*.hpp cpp/src/*.cpp cpp/bindings/*.cpp cpp/tests/*.cpp

cpp-test: build
	PRONGHORN_URDF=$$($(PY) -m pronghorn.model 2>/dev/null) build/py/pronghorn_tests

py-test: build
	$(PY) -m pytest

test: lint cpp-test py-test

# The tests too long for every run (marker `long`: the operator-driven course against a plant process)
test-long: build
	$(PY) -m pytest -m long

# The main job: the ORCA course. HEADLESS=1: the autonomous mission on simulated time, no browser;
# it prints the stage times and the inspection report (metrics and the path plot in $(OUT)/).
# Otherwise: the robot node runs the mission paced to wall time and the web console serves it.
demo: build
ifeq ($(HEADLESS),1)
	$(VENV)/bin/pronghorn run orca --seed $(or $(SEED),0) --plots $(OUT)/orca --metrics $(OUT)/orca.json
else
	VENV=$(VENV) OUT=$(OUT) bash scripts/demo.sh
endif

bench: build
	$(VENV)/bin/pronghorn bench controller --json $(OUT)/bench.json

# ros/pronghorn_msgs (a ROS 2 interface package for colcon) from comm/messages.py's definitions;
# a test fails while the checked-in copy is stale
ros-msgs: build
	$(PY) -m pronghorn.comm.ros_package ros/pronghorn_msgs

# The README's scenario table rerun: every scenario, seeds 0-9, 2 runs at a time; metrics in
# out/results/, the table in docs/results.md (scripts/results.py --help for a subset). Then the
# robots x scenarios table, seeds 0-4: docs/robots.md (scripts/robots.py); the README's E-stop table
# (scripts/estop_table.py) from the first's runs.
results: build
	$(PY) scripts/results.py
	$(PY) scripts/estop_table.py out/results --readme README.md
	$(PY) scripts/robots.py
	$(PY) scripts/friction_plot.py

# The course's Monte Carlo report (issue 18): 100 randomized courses on Ray, resumable (a rerun
# finishes what an interrupted one left); its summary and plots into docs/ and the README
results-course: build
	$(PY) scripts/course_mc.py

clean:
	rm -rf build $(OUT)
