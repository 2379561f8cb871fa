# make demo: set up and run the quick campaign; make test: set up and run the test suite.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup test demo bench lint clean

setup: $(STAMP)

$(STAMP): pyproject.toml Makefile
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# pip byte-compiles what it installs on one core; compileall does it on all of them, and it must happen
	# here, as these machines set PYTHONDONTWRITEBYTECODE (torch alone: 41 s -> 13 + 16 s on 2 cores).
	# A few files of some packages do not compile (tests written for other Pythons): their errors are not ours.
	$(BIN)/pip install --quiet --no-compile torch==2.13.0
	$(BIN)/pip install --quiet --no-compile -e '.[dev,ray]'
	$(BIN)/python -m compileall -q -j 0 $(VENV)/lib > /dev/null || true
	touch $(STAMP)

test: setup
	$(BIN)/python -m pytest -q --durations=15 $(PYTEST_ARGS)

demo: setup
	$(BIN)/python -m mdarqn_cli demo

bench: setup  # about 15 minutes on 2 cores: every section plus one measured paper-scale learn day
	$(BIN)/python -m mdarqn_cli bench --learn-day --json bench.json

lint: setup
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) build *.egg-info
