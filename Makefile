# navprop_ros: `make demo` and `make test` work on a fresh clone.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.navprop-setup
SCRATCH := build/colcon_ws

.PHONY: setup demo demo-table demo-live test pytest colcon bench clean

setup: $(STAMP)

# Idempotent: re-runs only when the pins or the package metadata change.
$(STAMP): requirements.txt constraints.txt setup.py setup.cfg package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt -c constraints.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@# setup.cfg sends scripts to lib/navprop_ros (the ament layout colcon needs); link them
	@# onto .venv/bin as well, so the console scripts are on the venv's PATH
	for script in $(VENV)/lib/navprop_ros/*; do \
	  [ -e "$$script" ] && ln -sf "../lib/navprop_ros/$$(basename $$script)" $(VENV)/bin/; \
	done; true
	touch $(STAMP)

# The main job on the bundled default: replay the report's 80-kt run (bags/report_run).
demo: setup
	$(VENV)/bin/navprop-replay bags/report_run --out out/demo
	@echo "budget plot: $(CURDIR)/out/demo/budget.png"

demo-table: setup
	$(VENV)/bin/navprop-demo

demo-live: setup
	$(VENV)/bin/navprop-live-demo

test: setup pytest colcon

pytest: setup
	$(PY) -m pytest -q test

# A real colcon build + colcon test of the package in a scratch workspace.
colcon: setup
	rm -rf $(SCRATCH) && mkdir -p $(SCRATCH)/src
	git ls-files -z -co --exclude-standard | tar --null -T - -cf - | (mkdir -p $(SCRATCH)/src/navprop_ros && tar -xf - -C $(SCRATCH)/src/navprop_ros)
	cd $(SCRATCH) && PATH=$(CURDIR)/$(VENV)/bin:$$PATH colcon build --event-handlers console_direct-
	cd $(SCRATCH) && PATH=$(CURDIR)/$(VENV)/bin:$$PATH colcon test --event-handlers console_direct- \
	  --pytest-args -m colcon
	cd $(SCRATCH) && PATH=$(CURDIR)/$(VENV)/bin:$$PATH colcon test-result --verbose

bench: setup
	for script in bench/*.py; do $(PY) $$script || exit 1; done

clean:
	rm -rf build install log $(VENV) .pytest_cache
