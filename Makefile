# heli-sil: the two commands are `make run` and `make test`; both create the environment first.
VENV      := ros_ws/.venv
PY        := $(VENV)/bin/python
STAMP     := $(VENV)/.installed
PYTHON    ?= python3
# pytest-xdist processes for the suite but the soak (a module stays in one, with its shared
# graph). The suite is half waiting on graphs and half CPU, so two overlap on 2 cores.
TEST_WORKERS ?= 2
# The 2-minute real-time soak is `make soak`, not part of `make test` (decided: its two minutes
# of wall time, alone, conflicted with the suite's time). Beside the CPU-bound tests it misses
# its deadlines (209 of 12,000 beside three workers, none alone on an idle machine), so it
# runs alone: on an idle machine, after a change to the plant's loop, pacing or the nodes' I/O.
# Our own modules' bytecode: with PYTHONDONTWRITEBYTECODE set (as on CI machines) every
# process compiled them from source again (pip compiles the installed packages' itself).
SOURCES   := heli_core heli_sil heli_plant_node reference_node pid_controller_node \
             nnpd_controller_node

.PHONY: env run test soak lint typecheck unit lock clean foxglove-client

env: $(STAMP)

# Re-installs only when the pins or the project metadata change, so `make env` is quick when
# the environment exists.
$(STAMP): requirements.lock pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.lock
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@touch $(VENV)/COLCON_IGNORE  # `colcon build` in ros_ws must not crawl the environment
	$(PY) -m heli_core.compile  # the Numba kernels into their cache (no node compiles at start)
	$(PY) -m compileall -q $(SOURCES)
	@touch $@

# Options for `heli-sil paper`, e.g. `make run PAPER_ARGS="--runs 20"` (the README's test).
PAPER_ARGS ?=

run: env
	$(PY) -m heli_core.compile
	$(VENV)/bin/heli-sil paper $(PAPER_ARGS)

test: env foxglove-client lint unit

# The live view's test speaks the Foxglove WebSocket protocol through Foxglove's own npm
# packages (exact versions in tests/foxglove_client/package-lock.json); node 20 and npm.
FOXGLOVE_CLIENT := tests/foxglove_client
foxglove-client: $(FOXGLOVE_CLIENT)/node_modules/.installed

$(FOXGLOVE_CLIENT)/node_modules/.installed: $(FOXGLOVE_CLIENT)/package-lock.json
	npm ci --prefix $(FOXGLOVE_CLIENT) --no-audit --no-fund --loglevel=error
	@touch $@

lint: env typecheck
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports  # the layers, rclpy's place and no import cycle (pyproject.toml)

# The whole product, strict (pyproject.toml: rclpy's and Dask's unannotated calls allowed where
# they are made)
typecheck: env
	$(VENV)/bin/mypy $(SOURCES)

unit: env
	$(PY) -m heli_core.compile  # quick when the kernels' cache is current
	$(PY) -m compileall -q $(SOURCES)
	$(VENV)/bin/pytest -q -n $(TEST_WORKERS) --dist loadfile -m "not soak" --durations=15  # no reruns: a test that needs one has found a race

soak: env
	$(PY) -m heli_core.compile
	$(VENV)/bin/pytest -q -rA -m soak  # alone, on an idle machine (see above)

# Regenerate the pins from requirements.in in a scratch environment.
lock:
	rm -rf /tmp/heli-sil-lock && $(PYTHON) -m venv /tmp/heli-sil-lock
	/tmp/heli-sil-lock/bin/pip install --quiet -U setuptools wheel -r requirements.in
	/tmp/heli-sil-lock/bin/pip freeze --all --exclude-editable | $(PYTHON) packaging/lock.py > requirements.lock

clean:
	rm -rf $(VENV) $(FOXGLOVE_CLIENT)/node_modules
