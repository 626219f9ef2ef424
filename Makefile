# Quick start: `make demo`, `make test`. Both create .venv when missing; `make demo` installs
# what the station runs on (the `station` extra: a 0.5 GB venv), `make test` adds the test
# extras (pytest, Playwright, MAVProxy, Dask, pyarrow: 1.9 GB in all).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
RUNTIME := $(VENV)/.installed-runtime
STAMP := $(VENV)/.installed

.PHONY: demo figures test test-parallel lint bench screenshots clean

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(RUNTIME): pyproject.toml | $(VENV)/bin/python
	$(BIN)/python -m pip install --quiet -e '.[station]'
	touch $(RUNTIME)

$(STAMP): pyproject.toml | $(VENV)/bin/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(RUNTIME) $(STAMP)

demo: $(RUNTIME)
	$(BIN)/fgcs demo --config configs/default_8.yaml

figures: $(RUNTIME)
	$(BIN)/fgcs simulate configs/paper_sim_8.yaml --duration 400
	$(BIN)/fgcs simulate configs/default_8.yaml
	$(BIN)/fgcs reproduce --out figures

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

# on an idle machine only: two workers, the flights one after another (tests/conftest.py);
# beside other load its flights fail (README, Limitations)
test-parallel: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python benchmarks/sim_speed.py
	$(BIN)/python benchmarks/station_load.py
	$(BIN)/python benchmarks/station_web.py
	$(BIN)/python benchmarks/replay_speed.py
	$(BIN)/python benchmarks/stock_tracking.py
	$(BIN)/python benchmarks/stock_stalls.py
	$(BIN)/python benchmarks/formation_holding.py
	$(BIN)/python benchmarks/sweep_speed.py

# The README's screenshots, taken by the browser tests themselves (so they show what is tested)
SHOTS := dashboard_1_live:dashboard map-basemap:map viser_scene:scene report:report
screenshots: $(STAMP)
	FGCS_ARTIFACTS=test-artifacts $(BIN)/python -m pytest -q tests/web/test_dashboard.py \
		tests/web/test_map.py tests/web/test_replay_page.py
	mkdir -p docs/screenshots
	for s in $(SHOTS); do cp test-artifacts/$${s%%:*}.png docs/screenshots/$${s##*:}.png; done

clean:
	rm -rf $(VENV) figures .pytest_cache
