# uuvgrukf: `make help` lists the targets. The environment lives in .venv (created on first use).
PY      ?= python3.11
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
EXTRAS  ?= dev,sweep,slurm
PIP_ARGS ?=
ARGS    ?=

.DEFAULT_GOAL := help
.PHONY: help setup test test-slow lint bench demo sweep paper estimators learning-curve plant families link mac replay currents clean
DEMO_RUN  := data/runs/demo
SWEEP_DIR := data/sweeps/loss_rate
PAPER_RUN := data/runs/paper

help: ## show this help
	@grep -E '^[a-zA-Z_-]+:.*?## ' $(MAKEFILE_LIST) | awk 'BEGIN {FS = ":.*?## "}; {printf "  make %-10s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	@command -v $(PY) >/dev/null 2>&1 || { echo "error: $(PY) not found (set PY=...)"; exit 2; }
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[$(EXTRAS)]" $(PIP_ARGS)
	@touch $(STAMP)

setup: $(STAMP) ## create .venv and install the package with its dev and sweep extras

test: $(STAMP) ## the fast test suite (slow checks excluded)
	$(BIN)/python -m pytest -q --durations=15 $(ARGS)

test-slow: $(STAMP) ## only the slow checks: full 1500 s scenarios, submitit
	$(BIN)/python -m pytest -q -m slow $(ARGS)

lint: $(STAMP) ## ruff
	$(BIN)/ruff check uuvgrukf tests benchmarks

bench: $(STAMP) ## issue 22 targets against the ceiling loop and numpy, in one process (ARGS: --quick --skip-suite --json PATH)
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

EST_DIR    := data/estimators
EST_PATHS  := paths.dataset=$(EST_DIR)/leader.parquet paths.model=$(EST_DIR)/gru.pt
EST_NOISE  := $(EST_DIR)/noise
# 20 drawn plans x 600 s per job by default; the training set: EST_GENERATE mixed-family episodes of 600 s (70 %
# train), chosen from `make learning-curve` (README "How much data the residual predictor needs")
EST_EPISODES ?= 20
EST_DURATION ?= 600
EST_GENERATE ?= 739
EST_EVAL   := evaluate.leader=drawn evaluate.episodes=$(EST_EPISODES) scenario.duration_s=$(EST_DURATION) \
	evaluate.chunk_episodes=20 hydra/launcher=joblib evaluate.progress=false
estimators: $(STAMP) ## the manoeuvre comparison: residual GRU on mixed families; kf, imm, gru_kf, hybrid on every kind x link; noise
	$(BIN)/uuvgrukf generate "generate.families=[paper,lawnmower,waypoints,yoyo,random]" generate.episodes=$(EST_GENERATE) \
		scenario.duration_s=$(EST_DURATION) $(EST_PATHS) hydra.run.dir=$(EST_DIR)/logs/generate
	$(BIN)/uuvgrukf train predictor=residual $(EST_PATHS) hydra.run.dir=$(EST_DIR)/logs/train
	rm -rf $(EST_DIR)/sweep $(EST_DIR)/delayed $(EST_NOISE)/sweep
	$(BIN)/uuvgrukf evaluate -m predictor=residual $(EST_PATHS) scenario=paper,lawnmower,waypoints,yoyo,random \
		channel=bernoulli,gilbert_elliott channel.loss_rate=0.1,0.3 channel.mean_burst=4 $(EST_EVAL) \
		"evaluate.estimators=[hold,kf,imm,gru,gru_kf,hybrid]" hydra.sweep.dir=$(EST_DIR)/sweep
	$(BIN)/uuvgrukf evaluate -m predictor=residual $(EST_PATHS) scenario=lawnmower,waypoints,yoyo,random \
		channel=bernoulli channel.loss_rate=0.3 channel.delay_s=2.0 $(EST_EVAL) \
		"evaluate.estimators=[kf,imm,gru,gru_kf,hybrid]" hydra.sweep.dir=$(EST_DIR)/delayed
	$(BIN)/uuvgrukf generate paths.dataset=$(EST_NOISE)/leader.parquet hydra.run.dir=$(EST_NOISE)/logs/generate
	$(BIN)/uuvgrukf train paths.dataset=$(EST_NOISE)/leader.parquet paths.model=$(EST_NOISE)/exact.pt \
		hydra.run.dir=$(EST_NOISE)/logs/train_exact
	$(BIN)/uuvgrukf train paths.dataset=$(EST_NOISE)/leader.parquet paths.model=$(EST_NOISE)/noisy.pt \
		"train.input_noise=[1.0,0.01,0.05,0.002]" hydra.run.dir=$(EST_NOISE)/logs/train_noisy
	$(BIN)/uuvgrukf evaluate -m paths.model=$(EST_NOISE)/exact.pt,$(EST_NOISE)/noisy.pt "channel.noise=[1.0,0.01,0.05,0.002]" \
		evaluate.episodes=$(EST_EPISODES) hydra/launcher=joblib evaluate.progress=false "evaluate.estimators=[kf,gru,gru_kf]" \
		hydra.sweep.dir=$(EST_NOISE)/sweep
	$(BIN)/python benchmarks/estimators_table.py $(EST_DIR)/sweep $(EST_DIR)/delayed $(EST_NOISE)/sweep --out $(EST_DIR)/estimators.md
	$(BIN)/uuvgrukf report $(EST_DIR)/sweep
	@echo "table: $(EST_DIR)/estimators.md; report: $(EST_DIR)/sweep/report/report.md"

# issue 20: one residual GRU per training-set size on one mixed dataset of 600-s episodes (same validation episodes)
LC_DIR   := data/learning_curve
LC_SIZES ?= 32,64,128,256,512
learning-curve: $(STAMP) ## the residual predictor's validation error against the number of training episodes
	$(BIN)/python benchmarks/learning_curve.py --out $(LC_DIR) --sizes $(LC_SIZES) scenario.duration_s=600 $(ARGS)

replay: $(STAMP) ## a glider's recorded mission as the leader (issue 21): hold/kf/imm/gru_kf at 10 % / 30 % loss (gru_kf: the GRU of make estimators)
	$(BIN)/python benchmarks/replay_demo.py $(ARGS)

plant: $(STAMP) ## §5.1 + §5.2 on plant=hydro (mismatch 0/0.2/0.4, RBF on/off) next to plant=fl (needs the GRU of make demo)
	@test -f data/models/gru.pt || { echo "error: no model at data/models/gru.pt; run make demo (or uuvgrukf generate && uuvgrukf train) first"; exit 2; }
	$(BIN)/python benchmarks/plant.py $(ARGS)

# make families (issue 10) on the defaults (1500-s episodes, 20 per job): generate + train + the 10-job sweep took
# 2 min 14 s on this 2-core machine with the compiled loop; FAM_ARGS=scenario.duration_s=600 shortens both stages
FAM_DIR      := data/families
FAM_PATHS    := paths.dataset=$(FAM_DIR)/leader.parquet paths.model=$(FAM_DIR)/gru.pt
FAM_ARGS     ?=
FAM_EPISODES ?= 20
families: $(STAMP) ## mixed-family GRU, then every scenario kind x loss 0.1/0.3 x the five estimators on drawn plans
	$(BIN)/uuvgrukf generate "generate.families=[paper,lawnmower,waypoints,yoyo,random]" $(FAM_PATHS) $(FAM_ARGS) hydra.run.dir=$(FAM_DIR)/logs/generate
	$(BIN)/uuvgrukf train $(FAM_PATHS) hydra.run.dir=$(FAM_DIR)/logs/train
	rm -rf $(FAM_DIR)/sweep
	$(BIN)/uuvgrukf evaluate -m $(FAM_PATHS) $(FAM_ARGS) scenario=paper,lawnmower,waypoints,yoyo,random \
		channel.loss_rate=0.1,0.3 evaluate.leader=drawn evaluate.episodes=$(FAM_EPISODES) evaluate.save_timeseries=3 \
		"evaluate.estimators=[ideal,hold,kf,gru,gru_kf]" hydra/launcher=joblib hydra.sweep.dir=$(FAM_DIR)/sweep \
		evaluate.progress=false
	$(BIN)/uuvgrukf report $(FAM_DIR)/sweep
	@echo "report: $(FAM_DIR)/sweep/report/report.md"

# make link (issue 18): the modem presets x formation spacing x delay compensation on/off, on drawn yo-yo leaders
# that keep their heading (every spacing) and drawn spirals (10 m only: a turning leader swings wide slots).
# One [paper, yoyo] dataset trains both GRUs: the paper's design (gru.pt: hold, kf, gru_kf) and the residual design
# (residual.pt: kf, hybrid); a GRU is one predictor per run, so each design is its own pair of sweeps (yoyo, spiral)
# under $(LINK_DIR)/sweep, reported together. The defaults (20 drawn plans x 900 s per job, 48 jobs) took 5 min 55 s
# on this 2-core machine from an empty kernel cache (generate compiles the loop: 84 s); with a burst layer on top,
# LINK_ARGS="channel.loss_rate=0.3 channel.mean_burst=2", 9 min 1 s (the GRUs predict at every lost packet)
LINK_DIR          := data/link
LINK_DATA         := paths.dataset=$(LINK_DIR)/leader.parquet
LINK_EPISODES     ?= 20
LINK_DURATION     ?= 900
LINK_GEN_EPISODES ?= 64
LINK_CHANNELS     ?= micromodem_fsk,micromodem_psk,s2c
LINK_DISTANCES    ?= 10,200,1000
LINK_ARGS         ?=
LINK_EVAL  = $(BIN)/uuvgrukf evaluate -m $(LINK_DATA) channel=$(LINK_CHANNELS) kalman.delay_compensation=true,false \
	evaluate.leader=drawn evaluate.episodes=$(LINK_EPISODES) scenario.duration_s=$(LINK_DURATION) \
	hydra/launcher=joblib evaluate.progress=false $(LINK_ARGS)
LINK_NEXT  := paths.model=$(LINK_DIR)/gru.pt "evaluate.estimators=[hold,kf,gru_kf]"
LINK_RES   := predictor=residual paths.model=$(LINK_DIR)/residual.pt "evaluate.estimators=[kf,hybrid]"
LINK_YOYO   = scenario=yoyo scenario.yoyo.legs=false formation.distance=$(LINK_DISTANCES)
LINK_SPIRAL = scenario=paper formation.distance=10
link: $(STAMP) ## the acoustic modems x spacing 10/200/1000 m x delay compensation: where hold, kf, gru_kf, hybrid break
	$(BIN)/uuvgrukf generate "generate.families=[paper,yoyo]" scenario.yoyo.legs=false generate.episodes=$(LINK_GEN_EPISODES) \
		scenario.duration_s=$(LINK_DURATION) $(LINK_DATA) hydra.run.dir=$(LINK_DIR)/logs/generate
	$(BIN)/uuvgrukf train $(LINK_DATA) paths.model=$(LINK_DIR)/gru.pt hydra.run.dir=$(LINK_DIR)/logs/train
	$(BIN)/uuvgrukf train predictor=residual $(LINK_DATA) paths.model=$(LINK_DIR)/residual.pt \
		hydra.run.dir=$(LINK_DIR)/logs/train_residual
	rm -rf $(LINK_DIR)/sweep
	$(LINK_EVAL) $(LINK_NEXT) $(LINK_YOYO) hydra.sweep.dir=$(LINK_DIR)/sweep/gru_yoyo
	$(LINK_EVAL) $(LINK_NEXT) $(LINK_SPIRAL) hydra.sweep.dir=$(LINK_DIR)/sweep/gru_spiral
	$(LINK_EVAL) $(LINK_RES) $(LINK_YOYO) hydra.sweep.dir=$(LINK_DIR)/sweep/residual_yoyo
	$(LINK_EVAL) $(LINK_RES) $(LINK_SPIRAL) hydra.sweep.dir=$(LINK_DIR)/sweep/residual_spiral
	$(BIN)/uuvgrukf report $(LINK_DIR)/sweep
	@echo "report: $(LINK_DIR)/sweep/report/report.md"

# make mac (issue 19): three followers on a shared half-duplex medium. UUV2 and UUV3 500 m aft-port and
# aft-starboard, UUV4 866 m astern (500 m behind both), on a quiet modem (channel.source_level_db=145, CHOSEN): the
# leader's packets reach UUV2 and UUV3 nearly always and UUV4 about a third of the time, and UUV4 hears its
# neighbours nearly always, the case relay is for. The PSK Micro-Modem (T_tx 0.35 s) and the S2C modem (0.053 s) x
# aloha/tdma (TDMA slots by the rule: T_tx + 866 m/c + guard) x relay off/on, kf and gru_kf (a GRU trained here on
# drawn yo-yo leaders), on drawn yo-yo leaders that keep their heading. The defaults (40 drawn plans x 900 s per job,
# 8 jobs) took 3 min 16 s on this 2-core machine from an empty kernel cache (generate compiles the loop: 93 s), 2 min
# 2 s with it warm
MAC_DIR          := data/mac
MAC_DATA         := paths.dataset=$(MAC_DIR)/leader.parquet paths.model=$(MAC_DIR)/gru.pt
MAC_EPISODES     ?= 40
MAC_DURATION     ?= 900
MAC_GEN_EPISODES ?= 48
MAC_CHANNELS     ?= micromodem_psk,s2c
MAC_SOURCE_LEVEL ?= 145
MAC_ARGS         ?=
MAC_FORMATION    := "formation.offsets=[[-433,-250,0],[-433,250,0],[-866,0,0]]" \
	"scenario.followers_init=[[-436.3,-254,12,0,0,1.5],[-430.3,255,8,0,0,1.5],[-869,4,12,0,0,1.5]]"
mac: $(STAMP) ## three followers on a shared medium: aloha/tdma x relay off/on x two modems, kf and gru_kf: where relay pays
	$(BIN)/uuvgrukf generate "generate.families=[yoyo]" scenario.yoyo.legs=false generate.episodes=$(MAC_GEN_EPISODES) \
		scenario.duration_s=$(MAC_DURATION) $(MAC_DATA) hydra.run.dir=$(MAC_DIR)/logs/generate
	$(BIN)/uuvgrukf train $(MAC_DATA) hydra.run.dir=$(MAC_DIR)/logs/train
	rm -rf $(MAC_DIR)/sweep
	$(BIN)/uuvgrukf evaluate -m $(MAC_DATA) channel=$(MAC_CHANNELS) channel.source_level_db=$(MAC_SOURCE_LEVEL) \
		channel.mac=aloha,tdma channel.relay=false,true scenario=yoyo scenario.yoyo.legs=false $(MAC_FORMATION) \
		evaluate.leader=drawn evaluate.episodes=$(MAC_EPISODES) scenario.duration_s=$(MAC_DURATION) \
		"evaluate.estimators=[kf,gru_kf]" hydra/launcher=joblib hydra.sweep.dir=$(MAC_DIR)/sweep evaluate.progress=false \
		$(MAC_ARGS)
	$(BIN)/uuvgrukf report $(MAC_DIR)/sweep
	@echo "report: $(MAC_DIR)/sweep/report/report.md"

# make currents (issue 23): the paper design's GRU on the default dataset (the paper's current), then kf and gru_kf on
# the paper's spiral and a yo-yo leader at 10 % and 30 % Bernoulli loss, under the paper's current and a Gauss-Markov
# current with a depth profile (benchmarks/currents.py; ARGS="--episodes N --duration S --profile [[z,f],...]")
CUR_DIR   := data/currents
CUR_PATHS := paths.dataset=$(CUR_DIR)/leader.parquet paths.model=$(CUR_DIR)/gru.pt
currents: $(STAMP) ## kf and gru_kf under the paper's current and a Gauss-Markov current with a depth profile
	$(BIN)/uuvgrukf generate $(CUR_PATHS) hydra.run.dir=$(CUR_DIR)/logs/generate
	$(BIN)/uuvgrukf train $(CUR_PATHS) hydra.run.dir=$(CUR_DIR)/logs/train
	$(BIN)/python benchmarks/currents.py --out $(CUR_DIR) --model $(CUR_DIR)/gru.pt $(ARGS)
	@echo "table: $(CUR_DIR)/currents.md"

clean: ## remove generated data (keeps .venv)
	rm -rf data/leader.parquet data/models data/runs data/sweeps data/logs data/paper data/estimators data/plant data/families \
		data/link data/link_lossy data/mac data/replay data/currents data/learning_curve
