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

.PHONY: help venv test bench perf lint format clean

help:
	@echo "make test   - install into .venv if needed, run the test suite"
	@echo "make bench  - install into .venv if needed, run the benchmark"
	@echo "make perf   - print solve-time and world-speed figures"
	@echo "make lint   - ruff and mypy"
	@echo "make clean  - remove generated outputs and caches (keeps .venv)"

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev,dask]'
	touch $(STAMP)

venv: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) -m scenarios.demo

perf: $(STAMP)
	$(PY) -m scenarios.demo --repeat 3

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
