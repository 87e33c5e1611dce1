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
# Python's bytecode cache stays on in every target, whatever the calling environment says:
# with PYTHONDONTWRITEBYTECODE set (and pip's --no-compile) each process (a test worker, a
# notebook kernel, a pool worker) would compile every module it imports from source again,
# about 1-2 s each; with it, the first import writes the .pyc and the others read it
unexport PYTHONDONTWRITEBYTECODE
# what `make install` compiles once, in two processes at the same time (2-core machine, cold: 31 -> 23 s):
# the numba code (into numba's cache: the exact flow's kernel in one process, about 21 s; the damper's
# DOP853 and the paper integrator's loop in the other, about 12 s), and, by importing them in the second,
# the bytecode of the modules that every test worker, notebook kernel and report worker imports (else
# the first two or three processes of a run, started together, would each compile them)
define WARM_KERNEL
from shimmylib.cache import warm_compiled; warm_compiled("kernel")
endef
define WARM_OTHERS
import shimmylib.cli, shimmylib.report, shimmylib.sweep, matplotlib.pyplot, ipykernel.kernelapp, papermill, nbconvert
import pytest, xdist, nbval.plugin, hypothesis, distributed
from shimmylib.cache import warm_compiled; warm_compiled("smooth_kernel", "paper")
endef
export WARM_KERNEL WARM_OTHERS
# the installer: uv (one wheel, taken by pip) resolves, downloads and unpacks the same packages
# as pip, in parallel, in 4 s where pip takes 31 s (2-core machine, no cache; the same versions:
# `pip freeze` of the two venvs differs only by uv itself). Where uv cannot be had or fails
# (it reads uv's settings, not pip's: a machine whose pip is told to use a mirror only), it is
# removed and pip installs as before
UV     := uv>=0.5,<1
# a timestamp and the seconds since the target started, before each part
T0     := $(shell date +%s)
STAMPED = @echo "[$$(date +%T), +$$(( $$(date +%s) - $(T0) )) s] $(1)"

.PHONY: install test lint unit notebooks report bench clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(call STAMPED,install ...)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-compile '$(UV)' \
	  && $(BIN)/uv pip install --quiet --python $(BIN)/python -e '.[test]' \
	  || { rm -f $(BIN)/uv $(BIN)/uvx; \
	       $(BIN)/python -m pip install --quiet --disable-pip-version-check --no-compile -e '.[test]'; }
	$(call STAMPED,compiling the numba code into its cache (shimmylib.cache.warm_compiled) and the bytecode of what the tests and kernels import ...)
	ok=0; $(BIN)/python -c "$$WARM_OTHERS" & others=$$!; \
	$(BIN)/python -c "$$WARM_KERNEL" || ok=1; wait $$others || ok=1; exit $$ok
	touch $(STAMP)
	$(call STAMPED,install done)

## make test: lint, then the unit and property tests and the notebooks under nbval (the
## acceptance tests) in one pool of $(JOBS) workers, longest first (conftest.py: each
## notebook's cells stay in one worker, in order; the notebooks share a cache made fresh for
## the run); the summary gives the time of each part
POOL = $(BIN)/python -m pytest -n $(JOBS) --dist loadgroup --no-loadscope-reorder -p no:randomly
NBVAL = --nbval-lax --nbval-current-env
test: install
	$(call STAMPED,lint (ruff) ...)
	$(BIN)/ruff check .
	$(call STAMPED,unit and property tests and notebooks under nbval (one pool of $(JOBS) workers) ...)
	$(POOL) --durations=15 $(NBVAL) notebooks tests
	$(call STAMPED,make test done)

lint: install
	$(BIN)/ruff check .

unit: install
	$(POOL) tests

notebooks: install
	$(POOL) $(NBVAL) notebooks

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
