# `make walk` / `make test` set everything up on a fresh machine (Python >= 3.11, gcc, make)
# and run the main job / the tests. An active virtual environment is used as it is;
# otherwise one is created in .venv.
PYTHON ?= python3
ifdef VIRTUAL_ENV
VENV := $(VIRTUAL_ENV)
else
VENV := $(CURDIR)/.venv
endif
PY := $(VENV)/bin/python
# The editable install maps each module file it saw: a new or moved source file needs a
# reinstall, so the stamp's name carries a hash of the list of files under src/.
SRC_LIST := $(shell find src -name '*.py' -o -name '*.c' -o -name '*.h' | LC_ALL=C sort | cksum | cut -d' ' -f1)
STAMP := $(VENV)/.cfmpc-installed-$(SRC_LIST)
ARGS ?=

.PHONY: setup walk media results check-robot test test-fast lint bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml CMakeLists.txt $(wildcard src/cfmpc/solver/csrc/*.c src/cfmpc/solver/csrc/*.h)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev,ray,import,video]'
	@rm -f $(VENV)/.cfmpc-installed*
	@touch $@

walk: setup
	$(VENV)/bin/cfmpc walk --out out/walk $(ARGS)
	@echo "plots: out/walk/plots/  log: out/walk/log.npz  summary: out/walk/summary.json"

# the README's animation: the default walk, rendered headless by the project's own command
media: setup
	$(VENV)/bin/cfmpc walk --out out/walk --no-plots --quiet --video docs/media/walk.gif \
		--size 640x360 --fps 10 $(ARGS)

# the README's table of figures: reruns the commands behind it into docs/results/ (about
# 10 min; run it on a quiet machine), then renders the table; ARGS="--table-only" only renders
results: setup
	$(PY) benchmarks/results.py $(ARGS)

check-robot: setup
	$(VENV)/bin/cfmpc check-robot $(ARGS)

test: setup
	$(PY) -m pytest $(ARGS)

test-fast: setup
	$(PY) -m pytest -m "not slow" $(ARGS)

lint: setup
	$(PY) -m ruff check src tests benchmarks

clean:
	rm -rf build .venv .pytest_cache .ruff_cache
