# hiatrack: every target creates .venv and installs the project first.
# `make demo` runs the main pipeline on the bundled fixtures; `make test` runs
# the test suite (what CI runs, through .ci/run).

PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
HIATRACK = $(VENV)/bin/hiatrack
OUT    ?= out
STAMP   = $(VENV)/.installed
PYTEST_JOBS ?= auto

.PHONY: all demo test fixtures bench experiments lint system-deps clean help

help:
	@echo "make demo         set up, then calibrate the bundled synthetic rig (results in $(OUT)/)"
	@echo "make test         set up, then run the test suite"
	@echo "make fixtures     regenerate fixtures/ bit for bit"
	@echo "make bench        speed figures"
	@echo "make experiments  accuracy figures against ground truth"
	@echo "make lint         ruff"

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(STAMP)

# Optional system packages. Debian's opencv-doc ships OpenCV's stereo
# checkerboard photos, which a test calibrates (it is skipped without them).
# Installed when we are root with apt; never fatal.
system-deps:
	@if [ ! -d /usr/share/doc/opencv-doc/examples/data ] && command -v apt-get >/dev/null 2>&1 \
	    && [ "$$(id -u)" = 0 ]; then \
	  echo "installing Debian's opencv-doc (OpenCV sample photos for a test)"; \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends opencv-doc >/dev/null 2>&1 \
	  || { apt-get update -q >/dev/null 2>&1 && DEBIAN_FRONTEND=noninteractive \
	       apt-get install -y -q --no-install-recommends opencv-doc >/dev/null 2>&1; } \
	  || echo "note: could not install opencv-doc; its test will be skipped"; \
	fi

demo: $(STAMP)
	$(HIATRACK) calibrate fixtures/calib-4cam -o $(OUT)/calib-4cam/calibration.toml \
	    --epipolar-check $(OUT)/calib-4cam/epipolar
	$(PY) experiments/calibration_accuracy.py $(OUT)/calib-4cam/calibration.toml \
	    fixtures/calib-4cam/ground_truth/calibration.toml

test: $(STAMP) system-deps
	$(PY) -m pytest -n $(PYTEST_JOBS) -q

fixtures: $(STAMP)
	$(PY) fixtures/make_fixtures.py

bench: $(STAMP)
	$(PY) bench/bench_calibration.py

experiments: $(STAMP)
	$(PY) experiments/calibration_accuracy.py --fixture fixtures/calib-4cam
	$(PY) experiments/opencv_agreement.py
	$(PY) experiments/calibration_noise.py

lint: $(STAMP)
	$(VENV)/bin/ruff check hiatrack cli tests bench experiments fixtures

clean:
	rm -rf $(OUT) .pytest_cache .ruff_cache
