# Two commands on a fresh machine (see README):  make reproduce   and   make test
# Each creates the virtual environment from requirements.txt the first time.

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.xrlab-installed
export MPLBACKEND := Agg
# one BLAS thread per process: the work is parallel over recordings (process pools), and
# multi-threaded BLAS on 2 cores oversubscribes (the calibration's small SVDs ran ~20x slower)
export OPENBLAS_NUM_THREADS ?= 1

.PHONY: setup test reproduce bench clean

$(STAMP): requirements.txt pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

setup: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest --nbmake tests $(wildcard notebooks/*.ipynb)

reproduce: $(STAMP)
	$(PY) -m xrlab reproduce

bench: $(STAMP)
	$(PY) benchmarks/run_all.py

clean:
	rm -rf $(VENV) reports build .pytest_cache
