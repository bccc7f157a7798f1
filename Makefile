# Each target bootstraps the virtual environment and the FMU by itself.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test test-quick bench fmu verify campaign clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

fmu: $(STAMP)
	$(BIN)/odin-cosim fmu build

demo: fmu
	$(BIN)/odin-cosim run paper-3d --out reports/paper-3d

# one pytest worker per core; the FMU is built before, so no two workers build it at once
test: fmu
	$(BIN)/python -m pytest -q -n auto

# the pre-commit loop: everything but the tests marked slow (closed loops, searches, builds)
test-quick: fmu
	$(BIN)/python -m pytest -q -n auto -m "not slow"

bench: fmu
	$(BIN)/odin-cosim bench --out reports/bench.json

verify: fmu
	$(BIN)/odin-cosim verify --out reports/verification

# 200 random fields, ours vs paper mode, one worker per core; --resume: a re-run only re-renders
campaign: fmu
	$(BIN)/odin-cosim campaign campaigns/fields-200.toml --out reports/campaign --resume

clean:
	rm -rf build reports/*/ $(VENV)
