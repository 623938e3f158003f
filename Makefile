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

COMPARED_POLICIES := ppo-default ppo-dual-trailing ppo-en50318-300 ppo-randomized sac-default

.PHONY: setup run test bench benchmark docs
setup: $(BIN)/.installed

run: setup
	$(BIN)/pantogym validate
	# the comparison's reference policies: PPO on each case's plant and SAC on the default one (the
	# benchmark's medians); the benchmark's leaderboards hold every method
	$(BIN)/pantogym compare --out agents/results --policies $(addprefix pantogym/policies/,$(COMPARED_POLICIES))
	$(BIN)/pantogym compare --actuators head-fast --speeds 300 320 --no-dual --no-robustness --out agents/results/head-fast \
		--policies pantogym/policies/ppo-head-actuator

test: setup
	$(BIN)/ruff check pantogym tests agents
	# two workers, one a core here; --dist loadgroup keeps the Ray tests (xdist_group "ray") on one of them
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup

bench: setup
	$(BIN)/pantogym bench

# the research benchmark: train the RL methods over three seeds on every task (hours on two cores;
# finished runs are kept), evaluate every method, write the leaderboards, ship each median run
benchmark: setup
	$(BIN)/pantogym benchmark --train --ship

docs: setup
	$(BIN)/python -m pip install --quiet -e ".[docs]"
	$(BIN)/mkdocs build --strict
