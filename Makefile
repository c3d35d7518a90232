# navprop_ros: `make demo` and `make test` work on a fresh clone.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.navprop-setup
SCRATCH := build/colcon_ws

.PHONY: setup demo demo-table demo-live test pytest colcon bench bench-pyins pyins-venv clean

setup: $(STAMP)

# Idempotent: re-runs only when the pins or the package metadata change.
$(STAMP): requirements.txt requirements-nodeps.txt constraints.txt setup.py setup.cfg package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt -c constraints.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps -r requirements-nodeps.txt \
	  -c constraints.txt
	@# a venv set up while allantools pulled numpydoc and Sphinx 3.5: remove them (Sphinx's
	@# setuptools command breaks colcon build on Python 3.11)
	$(PY) -m pip uninstall --quiet --disable-pip-version-check -y numpydoc Sphinx 2>/dev/null; true
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@# setup.cfg sends scripts to lib/navprop_ros (the ament layout colcon needs); link them
	@# onto .venv/bin as well, so the console scripts are on the venv's PATH
	for script in $(VENV)/lib/navprop_ros/*; do \
	  [ -e "$$script" ] && ln -sf "../lib/navprop_ros/$$(basename $$script)" $(VENV)/bin/; \
	done; true
	touch $(STAMP)

# The main job on the bundled default: replay the report's 80-kt run (bags/report_run).
demo: setup
	$(VENV)/bin/navprop-replay bags/report_run --out out/demo --overwrite
	@echo "budget plot: $(CURDIR)/out/demo/budget.png"

demo-table: setup
	$(VENV)/bin/navprop-demo --overwrite

demo-live: setup
	$(VENV)/bin/navprop-live-demo

test: setup pytest colcon

# Two passes: the node tests (real DDS, timing-sensitive) run alone; the rest on both cores.
pytest: setup
	$(PY) -m pytest -q -n 2 test --ignore=test/node
	$(PY) -m pytest -q test/node

# A real colcon build + colcon test of the package in a scratch workspace.
colcon: setup
	rm -rf $(SCRATCH) && mkdir -p $(SCRATCH)/src
	git ls-files -z -co --exclude-standard | tar --null -T - -cf - | (mkdir -p $(SCRATCH)/src/navprop_ros && tar -xf - -C $(SCRATCH)/src/navprop_ros)
	cd $(SCRATCH) && PATH=$(CURDIR)/$(VENV)/bin:$$PATH colcon build --event-handlers console_direct-
	cd $(SCRATCH) && PATH=$(CURDIR)/$(VENV)/bin:$$PATH colcon test --event-handlers console_direct- \
	  --pytest-args -m colcon
	cd $(SCRATCH) && PATH=$(CURDIR)/$(VENV)/bin:$$PATH colcon test-result --verbose

# null_subscriber.py is node_throughput's baseline process, not a benchmark; the soak runs
# 30 simulated minutes in real time (SOAK_MINUTES=3 for a shorter one)
BENCHES = node_throughput propagation replay_throughput soak allan outages fleet
SOAK_MINUTES ?= 30
bench: setup
	for b in $(BENCHES); do $(PY) bench/$$b.py $$( [ $$b = soak ] && echo --minutes $(SOAK_MINUTES) ) \
	  || exit 1; done

# The full model against pyins' run_feedforward_filter (bench/propagation.py --pyins). pyins
# lives in its own venv for this bench only, never as a dependency of the package; pandas is
# what pyins imports without declaring it. Pass e.g. PYINS_ARGS='--span 600' to extrapolate.
PYINS_VENV ?= build/pyins-venv
PYINS_PY := $(PYINS_VENV)/bin/python
PYINS_PINS := python-ins==1.0.1 numpy==2.4.6 scipy==1.17.1 numba==0.68.1 llvmlite==0.50.0 \
	pandas==3.1.2 python-dateutil==4.0.0 tzdata==2026.6
PYINS_ARGS ?=
ONE_THREAD := OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1

# Idempotent: installs only when the venv is missing or its recorded pins differ.
pyins-venv:
	@if ! grep -qxF '$(PYINS_PINS)' $(PYINS_VENV)/.pyins-pins 2>/dev/null; then \
	  set -e; test -x $(PYINS_PY) || $(PYTHON) -m venv $(PYINS_VENV); \
	  $(PYINS_PY) -m pip install --quiet --disable-pip-version-check $(PYINS_PINS); \
	  echo '$(PYINS_PINS)' > $(PYINS_VENV)/.pyins-pins; \
	fi
	$(PYINS_PY) -c 'import pyins, importlib.metadata as m; print("python-ins", m.version("python-ins"))'

bench-pyins: setup pyins-venv
	$(ONE_THREAD) $(PY) bench/propagation.py --pyins $(PYINS_PY) $(PYINS_ARGS)

clean:
	rm -rf build install log $(VENV) .pytest_cache
