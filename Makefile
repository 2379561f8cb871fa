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
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[dev,ray]'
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
