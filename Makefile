# Two entry points: `make run` (main job) and `make test` (whole test suite). Each creates .venv if missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test bench gpu-check clean

$(STAMP): setup.cfg pyproject.toml requirements-cpu.txt
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -r requirements-cpu.txt
	$(BIN)/pip install --quiet -e ".[test,sweep]"
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/sb3-stitch train

test: $(STAMP)
	$(BIN)/python -m pytest -n 2 -q

bench: $(STAMP)
	$(BIN)/python bench/env_throughput.py
	$(BIN)/python bench/train_throughput.py
	$(BIN)/python bench/analysis_throughput.py

gpu-check: $(STAMP)
	$(BIN)/python bench/gpu_check.py

clean:
	rm -rf $(VENV)
