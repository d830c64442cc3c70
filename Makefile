# Two commands do everything on a fresh Debian machine:
#   make run    the main job on its default suite
#   make test   the test suite
# Both create the virtual environment (and install the system packages) when it is missing.
PY      ?= $(shell command -v python3.11 || command -v python3)
VENV    ?= .venv
PYTHON  := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
SUITE   ?= suites/doublebin.yaml
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: run test bench lint system-deps venv clean

$(STAMP): pyproject.toml scripts/install_system_deps.sh
	bash scripts/install_system_deps.sh
	test -x $(PYTHON) || $(PY) -m venv $(VENV)
	# torch first, pinned, so nothing later pulls a CUDA build
	$(PYTHON) -m pip install -q torch==2.13.0
	$(PYTHON) -m pip install -q -e '.[dev]'
	# gymnasium.make("sgmp/...") without `import sgmp_bench` (gymnasium 1.x has no plugins)
	$(PYTHON) -m sgmp_bench.gym_hook
	touch $(STAMP)

venv: $(STAMP)

system-deps:
	bash scripts/install_system_deps.sh

run: $(STAMP)
	$(PYTHON) -m sgmp_bench run $(SUITE)

test: $(STAMP)
	$(VENV)/bin/ruff check sgmp_bench backends policies tests scripts
	# the tests pass in any order: pytest-randomly shuffles them within each file every run and
	# prints its seed (add --randomly-seed=SEED to replay an order)
	$(PYTHON) -m pytest tests --ignore=tests/bench -rs -n auto --dist loadfile -p randomly
	$(PYTHON) -m pytest tests/bench --benchmark-disable -rs -n auto -p no:randomly

# one core, as the targets are stated (taskset where it exists), timed in CPU time so that a
# busy host moves the figures less
TASKSET := $(shell command -v taskset >/dev/null 2>&1 && echo taskset -c 0)

bench: $(STAMP)
	mkdir -p results/bench
	$(TASKSET) $(PYTHON) -m pytest tests/bench --benchmark-only -p no:randomly --benchmark-timer=time.process_time --benchmark-json=results/bench/latest.json

lint: $(STAMP)
	$(VENV)/bin/ruff check sgmp_bench backends policies tests scripts

clean:
	rm -rf $(VENV)
