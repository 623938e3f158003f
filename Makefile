# Idempotent set-up: a local virtual environment, rebuilt only when pyproject.toml changes.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[plot,test]"
	touch $@

.PHONY: setup run test bench
setup: $(BIN)/.installed

run: setup
	$(BIN)/pantogym validate

test: setup
	$(BIN)/ruff check pantogym tests agents
	$(BIN)/python -m pytest -q

bench: setup
	$(BIN)/pantogym bench
