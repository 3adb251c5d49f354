PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: setup demo test bench lint template clean

setup: $(BIN)/mocagen

$(BIN)/mocagen: pyproject.toml
	bash .ci/setup
	@touch $@

template: setup
	$(BIN)/mocagen template build

demo: template
	$(BIN)/mocagen build recipes/demo.yaml

test: setup
	$(BIN)/python -m pytest -q tests

bench: template
	$(BIN)/mocagen bench

lint: setup
	$(BIN)/ruff check mocagen tests
	$(BIN)/mypy mocagen

clean:
	rm -rf out build *.egg-info
