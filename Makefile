# heli-sil: the two commands are `make run` and `make test`; both create the environment first.
VENV      := ros_ws/.venv
PY        := $(VENV)/bin/python
STAMP     := $(VENV)/.installed
PYTHON    ?= python3
# pytest-xdist processes for the suite but the soak (a module stays in one, with its shared
# graph). The suite is half waiting on graphs and half CPU, so two overlap on 2 cores.
TEST_WORKERS ?= 2
# The soak runs beside them, and they run at this niceness: the soak's real-time graph (0.2 of
# a core) then gets the CPU whenever it wakes. At the same priority, beside three workers, it
# missed 209 of 12,000 deadlines (its bound is 120), so it used to run alone, after the rest.
TEST_NICE ?= 15
# Our own modules' bytecode: with PYTHONDONTWRITEBYTECODE set (as on CI machines) every
# process compiled them from source again (pip compiles the installed packages' itself).
SOURCES   := heli_core heli_sil heli_plant_node reference_node pid_controller_node \
             nnpd_controller_node

.PHONY: env run test lint typecheck unit lock clean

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

run: env
	$(PY) -m heli_core.compile
	$(VENV)/bin/heli-sil paper

test: env lint typecheck unit

lint: env
	$(VENV)/bin/ruff check .

typecheck: env
	$(VENV)/bin/mypy heli_core

# No reruns: a test that needs one has found a race. The soak's report follows the rest's.
unit: env
	$(PY) -m heli_core.compile  # quick when the kernels' cache is current
	$(PY) -m compileall -q $(SOURCES)
	@soak_log=$$(mktemp); \
	$(VENV)/bin/pytest -q -rA -p no:cacheprovider -m soak > $$soak_log 2>&1 & soak=$$!; \
	echo "the soak runs beside the rest (pid $$soak); its report follows"; \
	nice -n $(TEST_NICE) $(VENV)/bin/pytest -q -n $(TEST_WORKERS) --dist loadfile -m "not soak" --durations=15; rest=$$?; \
	wait $$soak; soaked=$$?; echo "== the soak"; cat $$soak_log; rm -f $$soak_log; \
	test $$rest -eq 0 && test $$soaked -eq 0

# Regenerate the pins from requirements.in in a scratch environment.
lock:
	rm -rf /tmp/heli-sil-lock && $(PYTHON) -m venv /tmp/heli-sil-lock
	/tmp/heli-sil-lock/bin/pip install --quiet -U setuptools wheel -r requirements.in
	/tmp/heli-sil-lock/bin/pip freeze --all --exclude-editable | $(PYTHON) tools/lock.py > requirements.lock

clean:
	rm -rf $(VENV)
