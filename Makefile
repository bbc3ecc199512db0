# Two entry points: `make demo` (set up, then run the main job) and `make test` (set up, then test).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test setup lint format clean

$(BIN)/deeppack: requirements.txt pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet -r requirements.txt
	$(BIN)/pip install --quiet --no-deps -e .
	touch $@

setup: $(BIN)/deeppack

demo: setup
	$(BIN)/deeppack evaluate --show

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	$(BIN)/pytest -n 2 -q

format: setup
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info
