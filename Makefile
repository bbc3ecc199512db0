# Two entry points: `make demo` (set up, then run the main job) and `make test` (set up, then test).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test setup lint format clean chromium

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

# The web view's browser test drives Debian's chromium (Playwright cannot download a browser
# here); installed when missing and we are root, else that one test is skipped with the reason.
chromium:
	@if ! command -v chromium >/dev/null 2>&1 && [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
		echo "installing chromium for tests/test_serve_browser.py"; \
		{ apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; } \
			|| echo "chromium could not be installed: tests/test_serve_browser.py will skip, saying why"; \
	fi

test: lint chromium
	$(BIN)/pytest -n 2 -q

format: setup
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info
