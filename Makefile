# Quick start: `make demo`, `make test`. Both create .venv when missing and install the
# project with its test extras into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo figures test lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/fgcs demo --config configs/default_8.yaml

figures: $(STAMP)
	$(BIN)/fgcs simulate configs/paper_sim_8.yaml --duration 400
	$(BIN)/fgcs simulate configs/default_8.yaml
	$(BIN)/fgcs reproduce --out figures

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python benchmarks/sim_speed.py
	$(BIN)/python benchmarks/station_load.py
	$(BIN)/python benchmarks/station_web.py
	$(BIN)/python benchmarks/replay_speed.py
	$(BIN)/python benchmarks/stock_tracking.py
	$(BIN)/python benchmarks/formation_holding.py

clean:
	rm -rf $(VENV) figures .pytest_cache
