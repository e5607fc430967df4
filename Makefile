# The README's quick start: `make demo` and `make test`.
# Every install goes through constraints.txt, the lock of the exact versions the tests and the
# shipped figures were made with; pyproject.toml keeps compatible ranges for library users.
PY      ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
LOCK    := constraints.txt
STAMP   := $(VENV)/.installed
PIP     := $(BIN)/python -m pip install -q -c $(LOCK)

.PHONY: demo test test-slow bench install clean format

$(BIN)/python:
	$(PY) -m venv $(VENV)

# torch first: the CPU build on disk satisfies the range in pyproject.toml, so pip pulls no CUDA build.
# The project is built with the locked setuptools (no build isolation), so the build is pinned too.
$(STAMP): pyproject.toml $(LOCK) | $(BIN)/python
	$(PIP) pip setuptools
	$(PIP) torch==2.13.0
	$(PIP) --no-build-isolation -e '.[test,fast]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/socialdrive demo

# Lint and format check (ruff), types on the public API (mypy), then the suite.
test: $(STAMP)
	-@bash scripts/ensure-browser.sh
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -q

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

bench: $(STAMP)
	$(BIN)/socialdrive bench all

clean:
	rm -rf $(VENV) build *.egg-info

# Apply the formatter and the safe lint fixes (what `make test` checks).
format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .
