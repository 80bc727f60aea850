# beamcart: two commands on a fresh machine -- `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# compiled code: beamcart's per-user cache (beamcart.core.jit; BEAMCART_CACHE_DIR overrides it)
export MPLBACKEND := Agg

.PHONY: install demo test test-all lint lint-check bench clean browser test-heavy

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/beamcart reproduce --quick --out out/demo --force

# Debian's chromium and chromium-driver for the browser tests (the HTML report, the explorer
# driven by Selenium): installed when we are root with apt, as on CI; elsewhere those tests are
# skipped with a message
CHROMIUM := $(shell command -v chromium 2>/dev/null)
CHROMEDRIVER := $(shell command -v chromedriver 2>/dev/null)
browser:
ifeq ($(and $(CHROMIUM),$(CHROMEDRIVER)),)
	@if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium \
	    chromium-driver) >/dev/null 2>&1 \
	    || echo "note: could not install chromium/chromium-driver; the browser tests will skip"; \
	else echo "note: chromium or chromium-driver missing (not root); the browser tests will skip"; fi
endif

lint-check: $(STAMP)
	$(PY) -m ruff check src tests benchmarks examples
	$(PY) -m ruff format --check src tests benchmarks examples
	$(PY) -m mypy

# pytest-xdist: two worker processes, whole test files to one worker (module fixtures once)
XDIST := -n 2 --dist loadfile

# the everyday suite: lint, then every test but the system tests (processes, clusters, the whole
# reproduction, the browser) and the slow many-mode cases
test: lint-check
	$(PY) -m pytest -m "not slow and not system" -q $(XDIST)

# everything, as CI runs it: the library's tests on two workers, then the system tests alone
# (they time Ctrl-C answers and race real processes, so they get the machine to themselves)
test-all: lint-check browser
	$(PY) -m pytest -m "not heavy and not system" -q $(XDIST)
	$(PY) -m pytest -m "system and not heavy" -q

# the larger variants of checks test-all runs smaller (3-mode SymPy derivation of the exact
# kinematics, its 16-mode energy conservation at tip 0.5): ~20 min more, not in CI
test-heavy: $(STAMP)
	$(PY) -m pytest -m heavy -q

lint: $(STAMP)
	$(PY) -m ruff check --fix src tests benchmarks examples
	$(PY) -m ruff format src tests benchmarks examples
	$(PY) -m mypy

bench: $(STAMP)
	$(PY) benchmarks/bench_simulate.py

clean:
	rm -rf $(VENV) .cache out build src/*.egg-info
