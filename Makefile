# uuvgrukf: `make help` lists the targets. The environment lives in .venv (created on first use).
PY      ?= python3.11
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
EXTRAS  ?= dev,sweep,slurm
ARGS    ?=

.DEFAULT_GOAL := help
.PHONY: help setup test test-slow lint bench demo sweep paper clean

help: ## show this help
	@grep -E '^[a-zA-Z_-]+:.*?## ' $(MAKEFILE_LIST) | awk 'BEGIN {FS = ":.*?## "}; {printf "  make %-10s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	@command -v $(PY) >/dev/null 2>&1 || { echo "error: $(PY) not found (set PY=...)"; exit 2; }
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[$(EXTRAS)]"
	@touch $(STAMP)

setup: $(STAMP) ## create .venv and install the package with its dev and sweep extras

test: $(STAMP) ## the fast test suite (slow checks excluded)
	$(BIN)/python -m pytest -q $(ARGS)

test-slow: $(STAMP) ## only the slow checks: full 1500 s scenarios, submitit
	$(BIN)/python -m pytest -q -m slow $(ARGS)

lint: $(STAMP) ## ruff
	$(BIN)/ruff check uuvgrukf tests benchmarks

bench: $(STAMP) ## benchmarks: batched vs one-episode throughput, KF backends, training, pipeline
	$(BIN)/python benchmarks/bench.py $(ARGS)

demo: $(STAMP) ## generate -> evaluate on defaults
	$(BIN)/uuvgrukf generate
	$(BIN)/uuvgrukf evaluate hydra.run.dir=data/runs/demo

clean: ## remove generated data (keeps .venv)
	rm -rf data/leader.parquet data/models data/runs data/sweeps data/logs data/paper
