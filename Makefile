# Everything builds from nothing: `make demo` and `make test` create .venv first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint typecheck unit clean bench constraints

$(STAMP): pyproject.toml constraints.txt
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt -e '.[dev]'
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

# Newest versions within pyproject.toml's ranges, in a scratch environment: run `make test`
# after it, and commit constraints.txt only if the suite passes.
constraints:
	rm -rf .venv-constraints
	$(PY) -m venv .venv-constraints
	.venv-constraints/bin/pip install --quiet --upgrade pip
	.venv-constraints/bin/pip install --quiet -e '.[dev]'
	{ sed -n '1,3p' constraints.txt; .venv-constraints/bin/pip freeze --exclude-editable; } > constraints.txt.new
	mv constraints.txt.new constraints.txt
	rm -rf .venv-constraints
	rm -f $(STAMP)

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache build *.egg-info
