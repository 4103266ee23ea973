# Two entry points for a fresh machine: `make demo` and `make test`. Both create .venv first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: venv demo demo-train test test-all lint format bench

$(BIN)/activate: setup.cfg constraints.txt pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt torch==2.13.0
	$(BIN)/pip install --quiet -c constraints.txt -e ".[tests,zoo,postgres]"
	touch $(BIN)/activate

venv: $(BIN)/activate

demo: venv
	$(BIN)/python -m sb3_trustcomm demo

demo-train: venv
	$(BIN)/python -m sb3_trustcomm demo --train

test: venv
	$(BIN)/python -m pytest -q

test-all: venv
	$(BIN)/python -m pytest -q -m ""

lint: venv
	$(BIN)/ruff check sb3_trustcomm tests benchmarks examples tuning experiments
	$(BIN)/ruff format --check sb3_trustcomm tests benchmarks examples tuning experiments

format: venv
	$(BIN)/ruff check --fix sb3_trustcomm tests benchmarks examples tuning experiments
	$(BIN)/ruff format sb3_trustcomm tests benchmarks examples tuning experiments

bench: venv
	$(BIN)/python benchmarks/env_throughput.py
	$(BIN)/python benchmarks/policy_throughput.py
