# Idempotent set-up: a local virtual environment, rebuilt only when pyproject.toml changes.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# torch's CPU wheel first: a bare torch requirement would pull a multi-GB CUDA build
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e ".[plot,test,rl,control,benchmark,ray]"
	touch $@

.PHONY: setup run test bench benchmark docs
setup: $(BIN)/.installed

run: setup
	$(BIN)/pantogym validate
	$(BIN)/pantogym compare --out agents/results
	$(BIN)/pantogym compare --actuators head-fast --speeds 300 320 --no-dual --no-robustness --out agents/results/head-fast

test: setup
	$(BIN)/ruff check pantogym tests agents
	$(BIN)/python -m pytest -q

bench: setup
	$(BIN)/pantogym bench

# the research benchmark: train the RL methods over three seeds on every task (hours on two cores;
# finished runs are kept), evaluate every method, write the leaderboards, ship each median run
benchmark: setup
	$(BIN)/pantogym benchmark --train --ship

docs: setup
	$(BIN)/python -m pip install --quiet -e ".[docs]"
	$(BIN)/mkdocs build --strict
