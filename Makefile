# Everything builds from nothing: `make demo` and `make test` create .venv first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint typecheck unit clean bench

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/rgbw demo -o out/demo

lint: $(STAMP)
	$(BIN)/ruff check rgbw_service phone_bridge tests bench examples
	$(BIN)/ruff format --check rgbw_service phone_bridge tests bench examples

typecheck: $(STAMP)
	$(BIN)/mypy rgbw_service phone_bridge

unit: $(STAMP)
	$(BIN)/pytest -q

test: lint typecheck unit

# Every benchmark of `rgbw bench`, each with its default settings.
bench: $(STAMP)
	$(BIN)/rgbw bench rings
	$(BIN)/rgbw bench track
	$(BIN)/rgbw bench localize
	$(BIN)/rgbw bench serve
	$(BIN)/rgbw bench gil

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache build *.egg-info
