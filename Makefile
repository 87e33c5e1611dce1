# shimmylib: every target works from a fresh clone with Python 3.11, pip and make.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# the content-addressed cache of computed cycles and branches (shimmylib.cache), shared by
# the notebooks under nbval and by the report; `make clean` removes it
CACHE  := $(CURDIR)/.cache
# test workers (pytest-xdist); `make test JOBS=1` runs serially
JOBS   ?= 2
# a timestamp and the seconds since the target started, before each part
T0     := $(shell date +%s)
STAMPED = @echo "[$$(date +%T), +$$(( $$(date +%s) - $(T0) )) s] $(1)"

.PHONY: install test lint unit notebooks report bench clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(call STAMPED,install ...)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-compile -e '.[test]'
	touch $(STAMP)
	$(call STAMPED,install done)

## make test: lint, unit and property tests, then the notebooks under nbval (the acceptance tests)
test: install
	$(call STAMPED,lint (ruff) ...)
	$(BIN)/ruff check .
	$(call STAMPED,unit and property tests ...)
	$(BIN)/python -m pytest -n $(JOBS) --durations=15 tests
	$(call STAMPED,notebooks under nbval ...)
	SHIMMY_CACHE_DIR=$(CACHE) $(BIN)/python -m pytest -n $(JOBS) --dist loadfile --nbval-lax --nbval-current-env -p no:randomly notebooks
	$(call STAMPED,make test done)

lint: install
	$(BIN)/ruff check .

unit: install
	$(BIN)/python -m pytest -n $(JOBS) tests

notebooks: install
	SHIMMY_CACHE_DIR=$(CACHE) $(BIN)/python -m pytest -n $(JOBS) --dist loadfile --nbval-lax --nbval-current-env -p no:randomly notebooks

## make report: papermill runs every notebook into reports/ (atomically, in parallel, cached)
report: install
	$(call STAMPED,report ...)
	SHIMMY_CACHE_DIR=$(CACHE) $(BIN)/shimmy report
	$(call STAMPED,report done)

bench: install
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .hypothesis .ruff_cache $(CACHE)
	find . -name __pycache__ -prune -exec rm -rf {} +
