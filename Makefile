# Terrain Sketch: set-up and run targets for a Debian 12 machine.
#
#   make demo    install what is missing, sketch a sample DEM headless (qgis_process) and render PNGs
#   make test    install what is missing, run the test suite (pytest, headless)
#   make bench   run the rating benchmark
#
# Debian packages are installed only when one is missing (apt-get update first; sudo unless
# root).  Test tools go into .venv, made from Debian's Python (/usr/bin/python3, the one with
# QGIS) with --system-site-packages; a stamp file keeps that step from running twice.

SHELL := /bin/bash
SYSTEM_PYTHON := /usr/bin/python3
VENV := .venv
VENV_PYTHON := $(VENV)/bin/python
VENV_STAMP := $(VENV)/.installed
DEBIAN_PACKAGES := qgis python3-qgis qgis-providers gdal-bin python3-gdal python3-matplotlib \
                   python3-numba python3-venv python3-plotly
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

export QT_QPA_PLATFORM ?= offscreen

.PHONY: all deps venv test demo bench clean help

all: help

help:
	@echo "make demo   - sketch a sample DEM from the south and west headless, with PNGs (build/demo/)"
	@echo "make test   - run the tests"
	@echo "make bench  - run the rating benchmark"
	@echo "make clean  - remove build/ and .venv/"

deps:
	@missing=""; \
	for p in $(DEBIAN_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' "$$p" 2>/dev/null | grep -q "install ok installed" \
	    || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "Installing Debian packages:$$missing"; \
	  $(SUDO) apt-get update && \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $$missing; \
	fi

venv: $(VENV_STAMP)

$(VENV_STAMP): requirements-test.txt | deps
	test -x $(VENV_PYTHON) || $(SYSTEM_PYTHON) -m venv --system-site-packages $(VENV)
	$(VENV_PYTHON) -m pip install --disable-pip-version-check -q -r requirements-test.txt
	@$(VENV_PYTHON) -c "import numpy, sys; v = numpy.__version__; print('numpy', v, numpy.__file__); sys.exit(0 if v.startswith('1.24.') else 'numpy must be 1.24.x (Debian 12), not ' + v)"
	@$(VENV_PYTHON) -c "import qgis.core, osgeo.gdal, pytest, pytest_qgis, hypothesis, rdp, simplification"
	touch $@

test: venv
	$(VENV_PYTHON) -m pytest

demo: deps
	bash scripts/demo.sh

BENCH_STAMP := $(VENV)/.bench-installed

$(BENCH_STAMP): requirements-bench.txt $(VENV_STAMP)
	$(VENV_PYTHON) -m pip install --disable-pip-version-check -q -r requirements-bench.txt
	@$(VENV_PYTHON) -c "import numpy, sys; v = numpy.__version__; sys.exit(0 if v.startswith('1.24.') else 'numpy must be 1.24.x (Debian 12), not ' + v)"
	touch $@

bench: $(BENCH_STAMP)
	$(VENV_PYTHON) bench/bench_rating.py $(BENCH_ARGS)

clean:
	rm -rf build $(VENV) .pytest_cache .hypothesis
