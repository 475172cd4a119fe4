# Terrain Sketch: set-up and run targets for a Debian 12 machine.
#
#   make demo    install what is missing, sketch a sample DEM headless (qgis_process) and render PNGs
#   make test    install what is missing, run the test suite (pytest, headless) on the host's
#                QGIS 3.22, then the QGIS-facing tests on QGIS 3.40 LTR in a Debian trixie
#                chroot (scripts/qgis340_chroot.sh; built once into /var/cache/terrain-sketch,
#                skipped with a message where that is impossible; QGIS340=no skips it)
#   make test-qgis340   only the QGIS 3.40 part
#   make bench   run the benchmarks (rating, end to end, panorama, animation, designer, placement)
#
# Debian packages are installed only when one is missing (apt-get update first; sudo unless
# root).  Test tools go into .venv, made from Debian's Python (/usr/bin/python3, the one with
# QGIS) with --system-site-packages; a stamp file keeps that step from running twice.

SHELL := /bin/bash
SYSTEM_PYTHON := /usr/bin/python3
VENV := .venv
VENV_PYTHON := $(VENV)/bin/python
VENV_STAMP := $(VENV)/.installed
# ffmpeg: the animation's MP4 (OUTPUT_MP4; its tests skip without it).
DEBIAN_PACKAGES := qgis python3-qgis qgis-providers gdal-bin python3-gdal python3-matplotlib \
                   python3-numba python3-venv python3-plotly python3-pil ffmpeg
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

export QT_QPA_PLATFORM ?= offscreen

.PHONY: all deps venv test test-qgis340 demo bench clean help

all: help

help:
	@echo "make demo   - sketch a sample DEM from the south and west headless, with PNGs (build/demo/)"
	@echo "make test   - run the tests (QGIS 3.22 here, then 3.40 LTR in a trixie chroot)"
	@echo "make test-qgis340 - only the QGIS 3.40 LTR part"
	@echo "make bench  - run the rating, end-to-end, panorama, animation, designer and placement benchmarks"
	@echo "make package - the plugin zip for QGIS's Install from ZIP (in dist/)"
	@echo "make gallery - remake the gallery's pictures (docs/gallery.md) (docs/gallery/) from the sample DEM"
	@echo "make clean  - remove build/, dist/, .venv/ and the caches"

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

QGIS340 ?= yes

test: venv
	$(VENV_PYTHON) -m pytest
	@if [ "$(QGIS340)" = yes ]; then $(MAKE) --no-print-directory test-qgis340; \
	 else echo "QGIS 3.40 tests not run (QGIS340=$(QGIS340))"; fi

# Status 77 from the script: no chroot possible here (not root, no mirror...): say so, pass.
test-qgis340:
	@bash scripts/qgis340_chroot.sh test; rc=$$?; \
	if [ $$rc = 77 ]; then echo "*** QGIS 3.40 LTR tests SKIPPED: see the reason above ***"; \
	elif [ $$rc != 0 ]; then exit $$rc; fi

demo: deps
	bash scripts/demo.sh

BENCH_STAMP := $(VENV)/.bench-installed

$(BENCH_STAMP): requirements-bench.txt $(VENV_STAMP)
	$(VENV_PYTHON) -m pip install --disable-pip-version-check -q -r requirements-bench.txt
	@$(VENV_PYTHON) -c "import numpy, sys; v = numpy.__version__; sys.exit(0 if v.startswith('1.24.') else 'numpy must be 1.24.x (Debian 12), not ' + v)"
	touch $@

bench: $(BENCH_STAMP)
	$(VENV_PYTHON) bench/bench_rating.py $(BENCH_ARGS)
	$(VENV_PYTHON) bench/bench_panorama.py $(PANORAMA_BENCH_ARGS)
	$(VENV_PYTHON) bench/bench_animate.py
	$(VENV_PYTHON) bench/bench_designer.py
	$(VENV_PYTHON) bench/bench_placement.py

clean:
	rm -rf build $(DIST_DIR) $(VENV) .pytest_cache .hypothesis test/.hypothesis
	find . -name __pycache__ -type d -prune -exec rm -rf {} +

# The cartographer's toolkit (issue 4): the plugin zip and the gallery (docs/gallery.md).
.PHONY: package gallery
DIST_DIR ?= dist

package:
	$(SYSTEM_PYTHON) scripts/package.py --dist $(DIST_DIR)

gallery: deps
	bash scripts/gallery.sh
