# `make serve` and `make test` each do all set-up first (scripts/setup.sh), then their job.
VENV ?= .venv
BIN := $(VENV)/bin
PYTEST_ARGS ?=

.PHONY: setup serve test test-slow lint bench

setup:
	@bash scripts/setup.sh

# ARGS: runs or folders to serve (default: the shipped runs in checkpoints/), --host, --port, --open
serve: setup
	$(BIN)/cac-explain serve $(ARGS)

ESLINT := node_modules/.bin/eslint

test: setup
	$(BIN)/ruff check cac_explain tests benchmarks scripts
	@if [ -x $(ESLINT) ]; then $(ESLINT) web; else echo "eslint skipped: npm is not installed"; fi
	$(BIN)/python -m pytest -n 2 $(PYTEST_ARGS)

test-slow: setup
	$(BIN)/python -m pytest -m slow $(PYTEST_ARGS)

lint: setup
	$(BIN)/ruff check cac_explain tests benchmarks scripts
	$(BIN)/ruff format --check cac_explain tests benchmarks scripts
	$(ESLINT) web

bench: setup
	$(BIN)/python benchmarks/causal_discovery.py
	$(BIN)/python benchmarks/training_throughput.py
	$(BIN)/python benchmarks/study_throughput.py
	$(BIN)/python benchmarks/render.py
	$(BIN)/python benchmarks/serve.py
	$(BIN)/python benchmarks/serve_load.py
