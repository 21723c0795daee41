# Two entry points on a fresh machine:  `make demo` (main job) and `make test` (whole test suite).
# Both create .venv as needed. torch is pinned first so pip takes the local CPU build.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/proact demo

# The linters first (seconds): a style or type error fails the suite like a failing test.
lint: $(STAMP)
	$(VENV)/bin/ruff check src tests
	$(VENV)/bin/ruff format --check src tests
	$(VENV)/bin/mypy

test: lint
	$(PY) -m pytest -q -n 2 tests

bench: $(STAMP)
	$(VENV)/bin/proact bench control

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
