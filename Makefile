# mjxfoot: `make setup`, then `make test` / `make validate` / `make bench`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
export MJXFOOT_JAX_CACHE ?= $(CURDIR)/.jax_cache

.PHONY: setup test validate bench foot-mesh lint

setup:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[dev]"

test:
	$(BIN)/python -m pytest -q

validate:
	$(BIN)/mjxfoot validate-flex --out out/validate_flex.json
	$(BIN)/mjxfoot validate-mjx --out out/validate_mjx.json

bench:
	$(BIN)/mjxfoot bench --out out/bench.json

foot-mesh:
	$(BIN)/mjxfoot foot-mesh --out-dir models

lint:
	$(BIN)/ruff check mjxfoot tests
