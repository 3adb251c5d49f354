PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: setup demo test bench bench-device lint template lock clean

setup: $(BIN)/mocagen

$(BIN)/mocagen: pyproject.toml .ci/constraints.txt
	bash .ci/setup
	@touch $@

# Re-derive the body template from anny into $$MOCAGEN_CACHE (builds use the shipped one).
template: setup
	$(BIN)/mocagen template build

# Newest releases of every dependency, written to .ci/constraints.txt (then make test, commit).
lock:
	bash .ci/lock

demo: setup
	$(BIN)/mocagen build recipes/demo.yaml

test: setup
	$(BIN)/python -m pytest -q tests

bench: setup
	$(BIN)/mocagen bench

# One JSON document: ResNet-50 batch 128 trainer samples/s (fp32, mixed precision) and the
# EGL build rate with one worker per core; under 8 minutes on one GPU, a reduced CPU run without.
bench-device: setup
	timeout 480 $(BIN)/mocagen bench device

lint: setup
	$(BIN)/ruff check mocagen tests
	$(BIN)/mypy mocagen

clean:
	rm -rf out build *.egg-info
