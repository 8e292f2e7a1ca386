# One entry point for a fresh machine: `make demo` installs everything (system libraries
# included) and runs the demo; `make test` installs and runs the test suite (CI calls it).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# open3d needs libusb; Qt needs EGL/GL/xkbcommon/fontconfig/dbus, and the xcb helpers for a real window.
SYSTEM_PACKAGES := libusb-1.0-0 libegl1 libgl1 libxkbcommon0 libxkbcommon-x11-0 \
	libfontconfig1 libdbus-1-3 libglib2.0-0 libxcb-cursor0 libxcb-icccm4 libxcb-keysyms1 libxcb-xinerama0
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: demo test bench system install clean

demo: install
	$(BIN)/navgis demo -o navgis-demo

test: install
	QT_QPA_PLATFORM=offscreen $(BIN)/python -m pytest -m "not slow" -q

bench: install
	QT_QPA_PLATFORM=offscreen $(BIN)/python -m pytest -m slow -q
	$(BIN)/python tests/fuzzing.py --total 100000
	$(BIN)/python tests/benchmarks/bench_pipeline.py
	$(BIN)/python tests/benchmarks/bench_import.py
	cd tests/benchmarks && ../../$(BIN)/python bench_export.py
	$(BIN)/python tests/benchmarks/bench_localise.py
	$(BIN)/python tests/benchmarks/eval_scenes.py --back-end
	$(BIN)/python tests/benchmarks/eval_intel.py
	$(BIN)/python tests/benchmarks/eval_carmen.py
	$(BIN)/python tests/benchmarks/eval_carmen_offsets.py
	$(BIN)/python tests/benchmarks/bench_capture.py
	$(BIN)/python tests/benchmarks/bench_terrain.py
	$(BIN)/python tests/benchmarks/eval_calibration.py
	$(BIN)/python tests/benchmarks/eval_random_scenes.py --readme
	$(BIN)/python tests/benchmarks/eval_random_localisation.py --readme
	$(BIN)/python tests/benchmarks/eval_ground_follow.py
	$(BIN)/python tests/benchmarks/eval_register.py
	$(BIN)/python tests/benchmarks/eval_campus.py
	$(BIN)/python tests/benchmarks/bench_campus_scale.py
	$(BIN)/python tests/benchmarks/eval_campus_scene.py
	QT_QPA_PLATFORM=offscreen $(BIN)/python tests/benchmarks/bench_gui.py

system:
	@missing=$$(for p in $(SYSTEM_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
		echo "installing system packages: $$missing"; \
		$(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing; \
	fi

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

install: system $(BIN)/python
	$(BIN)/python -m pip install -q -e ".[test]"
	@# GDAL's validate_gpkg.py, which the tests run; --no-deps: its vector checks need no GDAL bindings
	$(BIN)/python -m pip install -q --no-deps "gdal-utils>=3.10"

clean:
	rm -rf $(VENV) navgis-demo build *.egg-info
