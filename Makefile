# Two commands do all set-up on a fresh clone: `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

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

test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2

demo: $(STAMP)
	$(BIN)/bench demo

lint: $(STAMP)
	$(BIN)/ruff check .

bench-all: $(STAMP)
	for b in benchmarks/*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info
