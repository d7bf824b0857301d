# lidarnav: the two commands are `make demo` and `make test`; both build .venv when it is missing.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean sysdeps

# Open3D (the perception peer in the tests) needs libusb from Debian: a system step, skipped when present.
sysdeps:
	@dpkg -s libusb-1.0-0 >/dev/null 2>&1 || { command -v apt-get >/dev/null && \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 >/dev/null) || \
	  echo "warning: libusb-1.0-0 not installed; Open3D peer tests will be skipped"; }
# Headless Chromium opens the suite report (lidarnav bench suite) in its test: also a system step.
	@command -v chromium >/dev/null 2>&1 || { command -v apt-get >/dev/null && \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) || \
	  echo "warning: chromium not installed; the report screenshot test will be skipped"; }

$(STAMP): pyproject.toml | sysdeps
	@test -x $(BIN)/python || $(PY) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/lidarnav demo --out out

lint: $(STAMP)
	$(BIN)/ruff check lidarnav tests benchmarks

test: $(STAMP) lint
	$(BIN)/python -m pytest -n 2 --durations=25 tests

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_sim.py

clean:
	rm -rf $(VENV) out .pytest_cache
