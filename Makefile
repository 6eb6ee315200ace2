# Set-up and everyday commands. Everything runs inside .venv, created on first use.
SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: venv demo test lint format bench mutation clean

$(STAMP): setup.py setup.cfg requirements.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -r requirements.txt
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation -e .
	@touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/tdavq demo

test: $(STAMP)
	$(BIN)/python -m pytest -q test

lint: $(STAMP)
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format . && $(BIN)/ruff check --fix .

bench: $(STAMP)
	$(BIN)/python bench/bench_core.py

# mutation testing by area (slow: not part of `make test`); `make mutation AREAS="bags core"`
AREAS ?=
mutation: $(STAMP)
	$(BIN)/python -m pip install -q "mutmut==3.8.*"
	$(BIN)/python bench/mutation.py $(AREAS)

clean:
	rm -rf $(VENV) build install log *.egg-info mutants mutants.log .mutation
