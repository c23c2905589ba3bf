# make repro: set up .venv and rebuild the whole pipeline on the embedded default (dvc repro).
# make test:  set up .venv and run the test suite.
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: setup repro test lint params clean

setup:
	@bash scripts/setup.sh $(VENV)

# dvc runs each stage's `python`: the one of .venv, first on PATH.
repro: setup
	PATH="$(abspath $(BIN)):$$PATH" dvc repro
	@echo "metrics: $(abspath metrics/headline.json) (dvc metrics show; the detail: metrics/*.json)"
	@echo "report: $(abspath reports/index.html)"

test: setup
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -n 2 --dist loadgroup   # two workers, grouped as tests/conftest.py says

lint: setup
	$(BIN)/ruff check .

params: setup
	$(BIN)/python -m src.params $(OVERRIDES)

clean:
	rm -rf data/raw data/terrain data/roughness models checkpoints evaluation metrics reports/index.html
