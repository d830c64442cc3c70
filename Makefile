# Two commands do everything on a fresh Debian machine:
#   make run    the main job on its default suite
#   make test   the test suite
# Both create the virtual environment (and install the system packages) when it is missing.
PY      ?= python3.11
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
	$(PYTHON) -m pip install -q --upgrade pip
	# torch first, pinned, so nothing later pulls a CUDA build
	$(PYTHON) -m pip install -q torch==2.13.0
	$(PYTHON) -m pip install -q -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

system-deps:
	bash scripts/install_system_deps.sh

run: $(STAMP)
	$(PYTHON) -m sgmp_bench run $(SUITE)

test: $(STAMP)
	$(PYTHON) -m pytest tests -rs
	$(PYTHON) -m pytest tests/bench --benchmark-disable -q

bench: $(STAMP)
	mkdir -p results/bench
	$(PYTHON) -m pytest tests/bench --benchmark-only --benchmark-json=results/bench/latest.json

lint: $(STAMP)
	$(VENV)/bin/ruff check sgmp_bench backends policies tests

clean:
	rm -rf $(VENV)
