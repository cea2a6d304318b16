# Two entry points do all set-up on a fresh machine: `make demo` and `make test`.
# Each creates .venv when missing and installs the package with the extras it needs.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
DEMO   ?= demo_out
FRAMES ?= 60
SEED   ?= 7

.PHONY: demo test lint unit clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed-run: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(VENV)/.installed-dev: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev,cluster]'
	touch $@ $(VENV)/.installed-run

demo: $(VENV)/.installed-run
	rm -rf $(DEMO)
	$(BIN)/fls3d simulate $(DEMO)/dataset --frames $(FRAMES) --seed $(SEED)
	$(BIN)/fls3d info $(DEMO)/dataset
	$(BIN)/fls3d calibrate $(DEMO)/dataset --out $(DEMO)/calibration --jobs 2
	$(BIN)/fls3d denoise $(DEMO)/dataset --calibration $(DEMO)/calibration/calibration.toml --out $(DEMO)/denoised
	cp $(DEMO)/dataset/truth/manual.toml $(DEMO)/manual.toml
	cp $(DEMO)/calibration/calibration.toml $(DEMO)/auto.toml
	$(BIN)/fls3d evaluate $(DEMO)/dataset --calibration $(DEMO)/manual.toml --against $(DEMO)/auto.toml --out $(DEMO)/evaluation
	$(BIN)/fls3d report $(DEMO)/dataset --calibration $(DEMO)/calibration/calibration.toml --out $(DEMO)/report
	@echo
	@echo "Demo done. Open $(abspath $(DEMO))/report/report.html for the whole picture. Also:"
	@echo "  $(abspath $(DEMO))/calibration/   calibration.toml/.json, frames.csv, overlays/ (contours before/after)"
	@echo "  $(abspath $(DEMO))/denoised/      cleaned clouds (PLY), keep masks, summary.json"
	@echo "  $(abspath $(DEMO))/evaluation/    tables.md and metrics.json: manual vs auto (the paper's Tables I and II)"

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy

unit: $(VENV)/.installed-dev
	$(BIN)/python -m pytest -n 2 -q

test: lint unit

clean:
	rm -rf $(VENV) $(DEMO) .mypy_cache .ruff_cache .pytest_cache
