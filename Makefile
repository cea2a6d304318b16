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
	$(BIN)/fls3d overlay $(DEMO)/dataset --calibration $(DEMO)/calibration/calibration.toml --out $(DEMO)/overlays --frames 0:$(FRAMES):10
	@echo
	@echo "Demo done. Pictures:"
	@echo "  $(abspath $(DEMO))/calibration/overlays/  FLS and cloud contours before/after, per-frame estimates"
	@echo "  $(abspath $(DEMO))/overlays/              the 3D points projected with the estimate, by truth label"

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy

unit: $(VENV)/.installed-dev
	$(BIN)/python -m pytest -n 2 -q

test: lint unit

clean:
	rm -rf $(VENV) $(DEMO) .mypy_cache .ruff_cache .pytest_cache
