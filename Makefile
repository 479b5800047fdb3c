# ineqbench: thin targets. Each creates .venv (and installs the project into it) when it is
# missing or older than pyproject.toml, so on a fresh clone `make test` and `make bench` are
# the only commands needed.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# One BLAS/OpenMP thread: the benchmark measures single-core solve times.
export OMP_NUM_THREADS := 1
export OPENBLAS_NUM_THREADS := 1
export MKL_NUM_THREADS := 1
# Python may keep its bytecode (the project's __pycache__ is ignored by git): with
# PYTHONDONTWRITEBYTECODE set, every test worker, subprocess and sweep worker compiles
# every module it imports from source again (about 9 s per interpreter here).
unexport PYTHONDONTWRITEBYTECODE

.PHONY: help venv test test-slow test-all bench perf lint format clean

help:
	@echo "make test   - install into .venv if needed, run the default test suite (not slow)"
	@echo "make test-all - the default suite and the slow closed-loop and sweep tests (CI)"
	@echo "make bench  - install into .venv if needed, run the benchmark into results/"
	@echo "make perf   - print solve-time, stack-build, world and harness speed figures"
	@echo "make lint   - ruff and mypy"
	@echo "make clean  - remove generated outputs and caches (keeps .venv)"

# The install goes through uv (from PyPI, into the venv): on this 2-core host it takes about
# 20 s where pip takes 2 to 2.5 min (CPU-bound: its resolver and byte-compiling every file);
# both pick the same versions. uv compiles no bytecode: Python writes it for the modules that
# are imported, once (PYTHONDONTWRITEBYTECODE is unset below). If uv cannot be installed or
# fails, pip does the same install.
EXTRAS := .[dev,dask,video,peers]
$(STAMP): pyproject.toml examples/plugin/pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	# the example plugin, installed from outside like a user's package (tested by make test)
	{ $(PY) -m pip install --quiet 'uv>=0.13,<1' \
	  && $(PY) -m uv pip install --python $(PY) --quiet -e '$(EXTRAS)' -e examples/plugin; } \
	|| { echo "uv install failed; installing with pip (about 2.5 min)"; \
	  $(PY) -m pip install --quiet --upgrade pip \
	  && $(PY) -m pip install --quiet -e '$(EXTRAS)' -e examples/plugin; }
	touch $(STAMP)

venv: $(STAMP)

# The default suite in two worker processes (one a core), each test file in one worker.
# `bench warm` first compiles every numba kernel once into the cache, in two processes
# (1 to 1.75 min on a fresh clone here, 7 s when the cache is warm); without it each test worker
# compiles every kernel it meets. A failure there is named and the tests still run.
test: $(STAMP)
	-$(PY) -m bench warm --workers 2
	$(PY) -m pytest -q -m "not slow" -n 2 --dist loadfile

# The long closed-loop runs, sweeps and the 1000-problem hard-generator checks (CI runs them).
test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

test-all: $(STAMP)
	$(PY) -m pytest -q

# The reference results: the paper's three trials, the continuity rate sweep and the
# action-change mission (transitions) with every compared method and variant, and the perf
# reference (solve times, Stack build, world, one run, the cost curves: 7 to 8 min of the
# perf step here, 3 of them the cost curves), in one folder (committed). The sweep writes into results.new/ and
# replaces results/ only when
# everything finished, so results/ is never a mix of two generations; RESUME=1 continues an
# interrupted results.new/. Each run command prints its plan and time estimate first.
BENCH_TMP := results.new
bench: $(STAMP)
	$(if $(RESUME),,rm -rf $(BENCH_TMP))
	-$(PY) -m bench warm --workers 2
	$(PY) -m bench run --suite paper --out $(BENCH_TMP) --no-report
	$(PY) -m bench run --suite continuity --out $(BENCH_TMP) --no-report
	$(PY) -m bench run --suite transitions --out $(BENCH_TMP) --no-report
	$(PY) -m bench perf --repeats 500 --json $(BENCH_TMP)/perf.json
	$(PY) -m bench report $(BENCH_TMP)
	rm -rf results && mv $(BENCH_TMP) results

perf: $(STAMP)
	$(PY) -m bench perf

lint: $(STAMP)
	$(PY) -m ruff check bench methods scenarios tests
	$(PY) -m ruff format --check bench methods scenarios tests
	$(PY) -m mypy

format: $(STAMP)
	$(PY) -m ruff format bench methods scenarios tests
	$(PY) -m ruff check --fix bench methods scenarios tests

clean:
	rm -rf out build *.egg-info .pytest_cache .ruff_cache .mypy_cache
	find . -name __pycache__ -not -path './.venv/*' -prune -exec rm -rf {} +
