# One command sets everything up and runs the demo; one sets up and runs the tests.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test venv clean

# The venv gets no pip of its own (making one costs ~15 s): $(PYTHON)'s pip installs into it
# (add more with `$(PYTHON) -m pip --python .venv/bin/python install ...`). --no-compile: Python
# compiles what the tests import when they import it, not every module of every dependency up front.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv --without-pip $(VENV)
	$(PYTHON) -m pip --python $(BIN)/python install --quiet --no-compile -e '.[test,cluster]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/intraoral demo

# the suite on every core (pytest-xdist): the tests are shared out, and a worker that runs out takes over
# part of a busy one's share
test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --dist worksteal

clean:
	rm -rf $(VENV) build *.egg-info
