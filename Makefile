# Two commands do all set-up on a fresh clone: `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

NODE_CLIENT := tests/live/node
NODE_STAMP := $(NODE_CLIENT)/node_modules/.installed

.PHONY: test demo lint bench-all clean

$(BIN)/python:
	$(PY) -m venv $(VENV)

# Re-install only when pyproject.toml changes (a second run costs seconds). Quietly: errors only
# (-qq), so that the first screen of `make demo` / `make test` is the bench's, not pip's.
$(STAMP): pyproject.toml | $(BIN)/python
	@echo "installing continuum-bench with its test, dev, live, dask and genicam extras into $(VENV)/ (errors only)"
	@$(BIN)/python -m pip install -qq --disable-pip-version-check --upgrade pip
	@$(BIN)/python -m pip install -qq --disable-pip-version-check -e '.[test,dev,live,dask,genicam]'
	@touch $(STAMP)

# The stock clients the tests run: the Foxglove WebSocket client (live view) and the TypeScript MCAP
# readers of Foxglove/Lichtblick (logs), pinned by the lockfile (~10 s, 20 MB).
# Without Node/npm on the machine it is skipped here and their tests say so.
$(NODE_STAMP): $(NODE_CLIENT)/package-lock.json
	@if command -v npm >/dev/null 2>&1; then \
		npm ci --prefix $(NODE_CLIENT) --no-audit --no-fund --loglevel=error && touch $(NODE_STAMP); \
	else echo "npm not found: the stock Foxglove client and MCAP reader tests will be skipped"; fi

test: $(STAMP) $(NODE_STAMP)
	$(BIN)/python -m pytest -q -n 2

demo: $(STAMP)
	$(BIN)/bench demo

lint: $(STAMP)
	$(BIN)/ruff check .

bench-all: $(STAMP)
	for b in benchmarks/*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info $(NODE_CLIENT)/node_modules
