# All set-up on a fresh machine is `make setup` (run by every other target that needs it).
SHELL := /bin/bash
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.setup-stamp
# torch first, pinned: an unpinned torch pulls a multi-GB CUDA build; this one is a local CPU wheel.
TORCH := torch==2.13.0
NPROC := $(shell nproc 2>/dev/null || echo 1)

.PHONY: bench-ablation setup test train demos mlflow-ui mlflow-ui-stop bench bench-solve bench-caher bench-caher-bc bench-algos clean

setup: $(STAMP)

$(STAMP): pyproject.toml Makefile
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip 2>&1 | grep -v "^WARNING: Location" || true
	$(BIN)/python -m pip install -q $(TORCH) 2>&1 | grep -v "^WARNING: Location" || true
	$(BIN)/python -m pip install -q -e ".[test]" 2>&1 | grep -v "^WARNING: Location" || true
	$(BIN)/python -c "import torch, mujoco, gymnasium_robotics, sklearn, hydra, mlflow; assert mujoco.__version__ == '3.11.0', mujoco.__version__"
	touch $(STAMP)

test: setup
	$(BIN)/python -m pytest -q

# One default run: TD3 + CAHER on FetchPush-v4 (see README for overrides).
train: setup
	$(BIN)/caher-train $(ARGS)

# Standard demonstration sets (both tasks x both qualities x 2000, plus 20000) in ./data.
demos: setup
	$(BIN)/caher-demos standard data_dir=data workers=$(NPROC)

MLFLOW_PORT ?= 5000
mlflow-ui: setup
	@echo "MLflow UI on http://127.0.0.1:$(MLFLOW_PORT) (store: sqlite:///mlruns.db); stop with Ctrl-C or 'make mlflow-ui-stop'"
	MLFLOW_SERVER_ENABLE_JOB_EXECUTION=false exec $(BIN)/mlflow ui --backend-store-uri sqlite:///mlruns.db \
	  --host 127.0.0.1 --port $(MLFLOW_PORT) --workers 1

mlflow-ui-stop:
	-pkill -f "mlflow.*ui.*--port $(MLFLOW_PORT)" ; pkill -f "uvicorn.*:$(MLFLOW_PORT)" ; pkill -f "gunicorn.*:$(MLFLOW_PORT)" ; true

# Speed: env steps/s, update ceiling vs ours, SB3 side by side, epoch split (SB3 is a bench-only extra).
bench: setup
	$(BIN)/python -m pip install -q -e ".[bench]" 2>&1 | grep -v "^WARNING: Location" || true
	$(BIN)/python benchmarks/bench_core.py

# Time to solve: td3_caher until eval success >= 0.9 (Push; PickAndPlace also reports its first >= 0.8), 2000 high demos.
# 0.4 updates per env step (the original HER code's 40 per cycle): less learning per epoch than the
# default 1, but more per second (see README, Benchmarks).
SOLVE = train.updates_per_cycle=40
bench-solve: setup
	$(BIN)/python benchmarks/train_curve.py algo=td3_caher task=push train.epochs=20 $(SOLVE) --stop-at 0.9
	$(BIN)/python benchmarks/train_curve.py algo=td3_caher task=pick_and_place train.epochs=30 $(SOLVE) --stop-at 0.9

# The method's learning curves (issue 4): 100 eval episodes per epoch, one seed.
bench-caher: setup
	$(BIN)/python benchmarks/train_curve.py algo=td3_caher task=push train.epochs=10 train.eval_episodes=100
	$(BIN)/python benchmarks/train_curve.py algo=td3_caher task=pick_and_place train.epochs=20 train.eval_episodes=100

# The same curves for td3_caher_bc (beyond the paper: + Q-filtered BC, Gaussian exploration only).
bench-caher-bc: setup
	$(BIN)/python benchmarks/train_curve.py algo=td3_caher_bc task=push train.epochs=10 train.eval_episodes=100
	$(BIN)/python benchmarks/train_curve.py algo=td3_caher_bc task=pick_and_place train.epochs=10 train.eval_episodes=100

# CAHER's parts switched off one at a time, 3 seeds x 3 epochs on FetchPush-v4 (mean +- sd).
bench-ablation: setup
	$(BIN)/python benchmarks/ablation.py --seeds 0 1 2 --epochs 3 -- task=push train.eval_episodes=100

# Every algorithm for a few epochs on FetchPush-v4, one summary line each.
bench-algos: setup
	$(BIN)/python benchmarks/bench_algos.py --epochs 3 --task push

clean:
	rm -rf runs outputs multirun
