# Two commands do everything on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: setup run test test-slow lint paper bench data bench-data verify-data bench-inference bench-scaling clean

# One id for every MLflow run of one `make run` (the runs' tag job_id; learn/tracking.py).
ifndef TREADWEAR_JOB_ID
export TREADWEAR_JOB_ID := $(shell date +%Y%m%d-%H%M%S)-make$(shell echo $$$$)
endif

# Every extra, at the exact versions of constraints.txt (README, "Installs"); then, side by side, the
# numba kernels compiled once (else every test and generation worker of a fresh checkout compiles
# them; one core) and the installed modules byte-compiled on every core (pip compiles them one by
# one: half of its time here; like pip, a file that does not compile is skipped; the packages' own
# test suites, never imported, are left out).
$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q --no-compile -c constraints.txt -e '.[train,export,cluster,sweep,dev]'
	$(BIN)/python scripts/compile_kernels.py & kernels=$$!; \
	$(BIN)/python -c "import compileall, re, sys; compileall.compile_dir(sys.prefix + '/lib', quiet=2, workers=0, rx=re.compile('site-packages/.+/tests/'))"; \
	compiled=$$?; wait $$kernels && test $$compiled -eq 0
	touch $(STAMP)

setup: $(STAMP)

## Main job: the paper's studies, the default dataset, every model on held-out wear levels,
## the exported CNN and predictions on held-out traces, drives and tracked tyre lives (README).
run: $(STAMP)
	$(BIN)/python scripts/reproduce_paper.py out_dir=runs/paper
	$(BIN)/python scripts/run_all.py
	$(BIN)/python scripts/export.py run_dir=runs/latest
	$(BIN)/python scripts/predict.py model=runs/latest/export/cnn.onnx input=runs/latest/export/heldout_sample.npz output=runs/latest/export/heldout_predictions.csv
	$(BIN)/python scripts/predict.py model=runs/latest/export/drive.onnx input=runs/latest/export/heldout_drives_sample.npz output=runs/latest/export/heldout_drive_predictions.csv
	$(BIN)/python scripts/predict.py model=runs/latest/export/drive.onnx tracker=runs/latest/export/tracker.json input=runs/latest/export/heldout_life_sample.npz output=runs/latest/export/heldout_life_predictions.csv

## The test suite (what CI runs), without the few slow end-to-end tests (marked `slow`: make test-slow).
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 -m "not slow"

## The slow end-to-end tests: a real MLflow server and served model, Hydra multirun and Optuna sweeps
## (CI runs them after make test).
test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 -m slow

## The linter pyproject.toml configures (what CI runs after the tests; also .pre-commit-config.yaml).
lint: $(STAMP)
	$(BIN)/ruff check physics learn scripts tests

## The paper's Figs. 11-13 and summary.json in runs/paper/.
paper: $(STAMP)
	$(BIN)/python scripts/reproduce_paper.py out_dir=runs/paper

## Throughput of simulate_batch against a per-trace loop.
bench: $(STAMP)
	$(BIN)/python scripts/bench_physics.py

## Default dataset: 98,304 traces -> data/strain-default (docs/dataset.md); re-running resumes.
data: $(STAMP)
	$(BIN)/python scripts/generate.py

## End-to-end dataset generation throughput (100,000 traces of 1024 angles).
bench-data: $(STAMP)
	$(BIN)/python scripts/bench_generate.py

## Checksums of the default dataset (exit 1 on corruption).
verify-data: $(STAMP)
	$(BIN)/python scripts/generate.py verify=data/strain-default

## ONNX Runtime latency (batch 1 / 256) and model size of the exported CNN.
bench-inference: $(STAMP)
	$(BIN)/python scripts/bench_inference.py --model runs/latest/export/cnn.onnx

## Scaling on this machine: generation with 1 / 2 workers, CNN training with 1 process / 2 DDP
## processes (docs/scaling.md).
bench-scaling: $(STAMP)
	$(BIN)/python scripts/bench_scaling.py

clean:
	rm -rf runs outputs multirun .pytest_cache build dist
