# All set-up on a fresh machine is `make setup` (run by every other target that needs it).
SHELL := /bin/bash
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.setup-stamp
# torch first, pinned: an unpinned torch pulls a multi-GB CUDA build; this one is a local CPU wheel.
TORCH := torch==2.13.0

.PHONY: setup test train demos mlflow-ui mlflow-ui-stop bench bench-algos bench-caher clean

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
	$(BIN)/caher-demos standard data_dir=data

MLFLOW_PORT ?= 5000
mlflow-ui: setup
	@echo "MLflow UI on http://127.0.0.1:$(MLFLOW_PORT) (store: sqlite:///mlruns.db); stop with Ctrl-C or 'make mlflow-ui-stop'"
	MLFLOW_SERVER_ENABLE_JOB_EXECUTION=false exec $(BIN)/mlflow ui --backend-store-uri sqlite:///mlruns.db \
	  --host 127.0.0.1 --port $(MLFLOW_PORT) --workers 1

mlflow-ui-stop:
	-pkill -f "mlflow.*ui.*--port $(MLFLOW_PORT)" ; pkill -f "uvicorn.*:$(MLFLOW_PORT)" ; pkill -f "gunicorn.*:$(MLFLOW_PORT)" ; true

bench: setup
	$(BIN)/python benchmarks/bench_core.py

clean:
	rm -rf runs outputs multirun
