# radt-lab: make serve | make test | make bench
# .venv is created on first use. torch==2.13.0 (a CPU build on this disk) goes in first, so that the
# project's `torch>=2.4` is already satisfied and pip never pulls a multi-GB CUDA build.
# The sweep (Ray Tune) and mlflow extras are installed too: `make test` runs their tests.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
PYTEST_ARGS ?=

.PHONY: venv serve lint test test-fast bench clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[dev,sweep,mlflow]'
	touch $(STAMP)

serve: $(STAMP)
	$(BIN)/radt-lab serve

# the house rules first ([tool.ruff] in pyproject.toml): lint, and the formatter's layout
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

test-fast: lint
	$(BIN)/python -m pytest -q -m "not slow" $(PYTEST_ARGS)

bench: $(STAMP)
	$(BIN)/pip install -q -e '.[dev,bench]'
	$(BIN)/python -m benchmarks.run

clean:
	rm -rf $(VENV) build *.egg-info
