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

.PHONY: all demo test fixtures bench experiments figures lint system-deps clean help

help:
	@echo "make demo         set up, then calibrate the bundled synthetic rig (results in $(OUT)/)"
	@echo "make test         set up, then run the test suite"
	@echo "make fixtures     regenerate fixtures/ bit for bit"
	@echo "make bench        speed figures"
	@echo "make experiments  accuracy figures against ground truth"
	@echo "make figures      redraw the documentation figures (docs/figures/)"
	@echo "make lint         ruff"

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(STAMP)

# System packages, installed when we are root with apt (never fatal):
# - libgl1 libegl1 (Mesa's software OpenGL through EGL): pyrender's offscreen
#   renderer for the shaded overlays; without them those overlays report what
#   is missing and everything else works.
# - opencv-doc: OpenCV's stereo checkerboard photos, which a test calibrates
#   (it is skipped without them).
APT_INSTALL = DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends
system-deps:
	@if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	  missing=""; \
	  ldconfig -p | grep -q 'libEGL.so.1' && ldconfig -p | grep -q 'libGL.so.1' \
	    && [ -n "$$(ls /usr/share/glvnd/egl_vendor.d/*mesa* 2>/dev/null)" ] \
	    || missing="libgl1 libegl1 libegl-mesa0 libgl1-mesa-dri"; \
	  [ -d /usr/share/doc/opencv-doc/examples/data ] || missing="$$missing opencv-doc"; \
	  if [ -n "$$missing" ]; then \
	    echo "installing system packages:$$missing"; \
	    $(APT_INSTALL) $$missing >/dev/null 2>&1 \
	    || { apt-get update -q >/dev/null 2>&1 && $(APT_INSTALL) $$missing >/dev/null 2>&1; } \
	    || echo "note: could not install$$missing (shaded overlays / a photo test may be skipped)"; \
	  fi; \
	fi

demo: $(STAMP) system-deps
	$(HIATRACK) calibrate fixtures/calib-4cam -o $(OUT)/calib-4cam/calibration.toml \
	    --epipolar-check $(OUT)/calib-4cam/epipolar
	$(PY) experiments/calibration_accuracy.py $(OUT)/calib-4cam/calibration.toml \
	    fixtures/calib-4cam/ground_truth/calibration.toml
	$(HIATRACK) model default $(OUT)/model.json
	$(HIATRACK) model export $(OUT)/model.json $(OUT)/body.glb \
	    --pose 'l_shoulder_elevation=90,l_elbow_flexion=90,l_shoulder_twist=-90'
	$(PY) experiments/synthesis_on_recordings.py --out $(OUT)/synthesis
	$(HIATRACK) track fixtures/two-elbow-rotation --model fixtures/two-elbow-rotation/ground_truth/model.json \
	    -o $(OUT)/tracking/two-elbow-rotation.h5 --frames 0:4 --video $(OUT)/tracking/two-elbow-rotation.mp4 \
	    --plot $(OUT)/tracking/two-elbow-rotation.png

test: $(STAMP) system-deps
	$(PY) -m pytest -n $(PYTEST_JOBS) -q

fixtures: $(STAMP)
	$(PY) fixtures/make_fixtures.py

bench: $(STAMP)
	$(PY) bench/bench_calibration.py
	$(PY) bench/bench_synthesis.py
	$(PY) bench/bench_chamfer.py
	$(PY) bench/bench_image_analysis.py
	$(PY) bench/bench_tracking.py
	$(PY) bench/bench_dtw.py
	$(PY) bench/bench_snake.py
	$(PY) bench/bench_head_ekf.py
	$(PY) bench/bench_acquisition.py

# A leading "-": the script exits 1 while one of its issue's acceptance
# targets is missed (it says which); make goes on to the next.
experiments: $(STAMP)
	$(PY) experiments/calibration_accuracy.py --fixture fixtures/calib-4cam
	$(PY) experiments/opencv_agreement.py
	$(PY) experiments/calibration_noise.py
	$(PY) experiments/synthesis_on_recordings.py --out $(OUT)/synthesis
	$(PY) experiments/image_analysis_on_recordings.py --debug-dir $(OUT)/image-analysis
	$(PY) experiments/tracking_on_recordings.py --out $(OUT)/tracking
	$(PY) experiments/tracking_on_recordings.py --prediction velocity --no-video --out $(OUT)/tracking-velocity
	$(PY) experiments/tracking_robustness.py
	$(PY) experiments/recognition_synthetic_streams.py
	$(PY) experiments/recognition_two_elbow_rotation.py --out $(OUT)/recognition
	$(PY) experiments/recognition_classify.py
	$(PY) experiments/snake_accuracy.py
	$(PY) experiments/snake_sequence.py
	-$(PY) experiments/head_ekf_accuracy.py
	$(PY) experiments/head_ekf_causal.py
	-$(PY) experiments/acquisition_accuracy.py
	-$(PY) experiments/acquisition_tracking.py

figures: $(STAMP) system-deps
	$(PY) docs/make_figures.py

lint: $(STAMP)
	$(VENV)/bin/ruff check hiatrack cli tests bench experiments fixtures

clean:
	rm -rf $(OUT) .pytest_cache .ruff_cache
