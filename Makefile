# Two set-up commands for a new machine: `make run` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEVSTAMP := $(VENV)/.installed-dev

.PHONY: run test test-fast lint bench clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/pip install -q -e .
	touch $(STAMP)

$(DEVSTAMP): $(STAMP)
	$(BIN)/pip install -q -e '.[dev]'
	touch $(DEVSTAMP)

run: $(STAMP)
	$(BIN)/fovcam up

# ruff over the Python, then a syntax check of the page's own ES modules (vendor/ excluded) where node
# exists; from stdin as a module, since node 20's `node --check f.js` passes a broken ES module
lint: $(DEVSTAMP)
	$(BIN)/ruff check controller server tests bench
	@if command -v node >/dev/null; then \
		for f in $$(find server/static -name '*.js' -not -path '*/vendor/*' | sort); do \
			node --input-type=module --check < $$f || { echo "node --check: $$f"; exit 1; }; \
		done; \
	else echo "node not found: skipping the syntax check of server/static/*.js"; fi

test: lint
	$(BIN)/python -m pytest -q --durations=25

test-fast: $(DEVSTAMP)
	$(BIN)/python -m pytest -q -m "not slow"

$(VENV)/.installed-bench: $(DEVSTAMP)
	$(BIN)/pip install -q -e '.[dev,bench]'
	touch $(VENV)/.installed-bench

bench: $(VENV)/.installed-bench
	$(BIN)/python -m bench

clean:
	rm -rf $(VENV) build *.egg-info
