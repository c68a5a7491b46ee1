# uuvgrukf: `make help` lists the targets. The environment lives in .venv (created on first use).
PY      ?= python3.11
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
EXTRAS  ?= dev,sweep,slurm
ARGS    ?=

.DEFAULT_GOAL := help
.PHONY: help setup test test-slow lint bench demo sweep paper families clean
DEMO_RUN  := data/runs/demo
SWEEP_DIR := data/sweeps/loss_rate
PAPER_RUN := data/runs/paper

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

demo: $(STAMP) ## the whole pipeline on defaults: generate -> train -> evaluate -> report
	$(BIN)/uuvgrukf generate
	$(BIN)/uuvgrukf train
	$(BIN)/uuvgrukf evaluate hydra.run.dir=$(DEMO_RUN)
	$(BIN)/uuvgrukf report $(DEMO_RUN)
	@echo "report: $(DEMO_RUN)/report/report.md (and report.html)"

sweep: $(STAMP) ## loss-rate sweep (0..0.5) with the joblib launcher, then its report (needs `make demo` first)
	@test -f data/models/gru.pt || { echo "error: no model at data/models/gru.pt; run make demo (or uuvgrukf generate && uuvgrukf train) first"; exit 2; }
	rm -rf $(SWEEP_DIR)
	$(BIN)/uuvgrukf evaluate -m channel.loss_rate=0,0.1,0.2,0.3,0.5 hydra/launcher=joblib hydra.sweep.dir=$(SWEEP_DIR) evaluate.progress=false
	$(BIN)/uuvgrukf report $(SWEEP_DIR)
	@echo "report: $(SWEEP_DIR)/report/report.md"

paper: $(STAMP) ## the experiment=paper preset end to end (one trajectory, absolute features)
	$(BIN)/uuvgrukf generate experiment=paper
	$(BIN)/uuvgrukf train experiment=paper
	$(BIN)/uuvgrukf evaluate experiment=paper hydra.run.dir=$(PAPER_RUN)
	$(BIN)/uuvgrukf report $(PAPER_RUN)
	@echo "report: $(PAPER_RUN)/report/report.md"

# make families (issue 10): 600-s episodes and 10 episodes per job instead of the defaults (1500 s, 20), so that
# generate + train + the 10-job sweep finish in about 15 minutes on 2 cores; override FAM_ARGS / FAM_EPISODES
FAM_DIR      := data/families
FAM_PATHS    := paths.dataset=$(FAM_DIR)/leader.parquet paths.model=$(FAM_DIR)/gru.pt
FAM_ARGS     ?= scenario.duration_s=600
FAM_EPISODES ?= 10
families: $(STAMP) ## mixed-family GRU, then every scenario kind x loss 0.1/0.3 x the five estimators on drawn plans
	$(BIN)/uuvgrukf generate generate.families=[paper,lawnmower,waypoints,yoyo,random] $(FAM_PATHS) $(FAM_ARGS) hydra.run.dir=$(FAM_DIR)/logs/generate
	$(BIN)/uuvgrukf train $(FAM_PATHS) hydra.run.dir=$(FAM_DIR)/logs/train
	rm -rf $(FAM_DIR)/sweep
	$(BIN)/uuvgrukf evaluate -m $(FAM_PATHS) $(FAM_ARGS) scenario=paper,lawnmower,waypoints,yoyo,random \
		channel.loss_rate=0.1,0.3 evaluate.leader=drawn evaluate.episodes=$(FAM_EPISODES) evaluate.save_timeseries=3 \
		"evaluate.estimators=[ideal,hold,kf,gru,gru_kf]" hydra/launcher=joblib hydra.sweep.dir=$(FAM_DIR)/sweep \
		evaluate.progress=false
	$(BIN)/uuvgrukf report $(FAM_DIR)/sweep
	@echo "report: $(FAM_DIR)/sweep/report/report.md"

clean: ## remove generated data (keeps .venv)
	rm -rf data/leader.parquet data/models data/runs data/sweeps data/logs data/paper data/families
