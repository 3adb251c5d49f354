PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: setup demo test bench bench-device lint template clean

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

# One JSON document: ResNet-50 batch 128 trainer samples/s (fp32, mixed precision) and the
# EGL build rate with one worker per core; under 8 minutes on one GPU, a reduced CPU run without.
bench-device: template
	timeout 480 $(BIN)/mocagen bench device

lint: setup
	$(BIN)/ruff check mocagen tests
	$(BIN)/mypy mocagen

clean:
	rm -rf out build *.egg-info
