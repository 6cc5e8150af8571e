# Quick start: `make run` and `make test` both build .venv from nothing (install, then compile the numba
# kernels once into their cache, so no run waits for them: bridge/warmup.py).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# pytest-xdist workers for `make test`: most of the suite waits on sockets and simulated clocks,
# so two workers on two cores take about 0.7 of the wall time of one (README, Tests).
TEST_JOBS ?= 2

.PHONY: setup run test test-fast test-study lint bench browser clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip >/dev/null
	$(BIN)/python -m pip install -e '.[test]'
	$(BIN)/python -m bridge.warmup
	touch $(STAMP)

setup: $(STAMP)

# The paper's boids scenario flown over MAVLink against the bundled mocks (lockstep; 47 s at load 4);
# the full 22000-step run: see README (survnet run scenarios/paper_boids.yaml --engine sitl).
run: $(STAMP)
	$(BIN)/survnet run scenarios/paper_boids.yaml --engine sitl --steps 2000 --out runs/quickstart

test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_JOBS) --dist loadgroup

# ruff (in the test extra) with the rules in pyproject.toml; CI runs it before the tests.
lint: $(STAMP)
	$(BIN)/ruff check groundsim planner bridge mock_autopilot tests benchmarks examples

# the study-length acceptance runs (tests marked study: a 22000-step sitl operation, ~20 min)
test-study: $(STAMP)
	SURVNET_STUDY=1 $(BIN)/python -m pytest -q -m study

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_JOBS) --dist loadgroup -m "not slow and not clients"

# Debian's headless Chromium and its driver, for the viewer's browser tests (tests/view/test_browser.py
# skip without them); ffmpeg is optional (survnet view --export run.mp4; GIF works without it).
browser:
	apt-get update && apt-get install -y chromium chromium-driver

# Issue 23's targets as ratios (RATIO lines, each with seconds and load), then the component figures.
bench: $(STAMP)
	$(BIN)/python benchmarks/bench_ratios.py
	$(BIN)/python benchmarks/bench_kernel_share.py
	$(BIN)/python benchmarks/bench_core.py
	$(BIN)/python benchmarks/bench_engines.py

clean:
	rm -rf $(VENV) runs build *.egg-info
