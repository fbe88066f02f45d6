# `make serve` and `make test` each do all set-up first (scripts/setup.sh), then their job.
VENV ?= .venv
BIN := $(VENV)/bin
PYTEST_ARGS ?=

.PHONY: setup serve test test-slow lint bench

setup:
	@bash scripts/setup.sh

# Until the dashboard lands (issue 6) there is no `serve` command; say so and show what exists.
serve: setup
	@if $(BIN)/cac-explain serve --help >/dev/null 2>&1; then \
		$(BIN)/cac-explain serve $(ARGS); \
	else \
		echo "cac-explain serve is not built yet; the commands that exist:"; \
		$(BIN)/cac-explain --help; \
	fi

test: setup
	$(BIN)/ruff check cac_explain tests benchmarks scripts
	$(BIN)/python -m pytest $(PYTEST_ARGS)

test-slow: setup
	$(BIN)/python -m pytest -m slow $(PYTEST_ARGS)

lint: setup
	$(BIN)/ruff check cac_explain tests benchmarks scripts
	$(BIN)/ruff format --check cac_explain tests benchmarks scripts

bench: setup
	$(BIN)/python benchmarks/causal_discovery.py
