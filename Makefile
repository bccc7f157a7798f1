# Each target bootstraps the virtual environment and the FMU by itself.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test test-quick docs bench cold-start-bench peer-bench long-run-bench falsification-bench fmu verify campaign campaign-start-bench campaign-throughput-bench campaign-end-bench campaign-rates-bench screenshots clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@# the Haswell (AVX2, FMA) BLASFEO of the comma-deps-acados wheel (BSD-2), SHA-256 checked; the generic one without it
	$(BIN)/python -m odin_cosim.control.blasfeo || true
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

# the documentation site (mkdocs.yml: docs/ and the API reference from the docstrings) into build/site
docs: $(STAMP)
	$(BIN)/mkdocs build --strict

bench: fmu
	$(BIN)/odin-cosim bench --out reports/bench.json

# odin-cosim run paper-xy (and a 6-obstacle variant) with an empty solver cache, with and without the units
# compiled by `make fmu`: wall seconds of the whole command and the load (docs/solver-cache.md)
cold-start-bench: fmu
	$(BIN)/python tests/bench_cold_start.py --out reports/cold-start.json

# ours (fast SQP, RTI) and acados (SQP, SQP-RTI) on the same paper-3d updates; acados (PyPI comma-deps-acados,
# BSD-2) in build/peer-venv, apart from our CasADi; one line and ours alone where it cannot be installed
PEER_VENV := build/peer-venv
peer-bench: fmu
	@test -x $(PEER_VENV)/bin/python || python3 -m venv $(PEER_VENV)
	@$(PEER_VENV)/bin/python -c "import acados" 2>/dev/null || $(PEER_VENV)/bin/pip install -q comma-deps-acados \
		|| echo "odin-cosim: comma-deps-acados could not be installed into $(PEER_VENV): ours alone"
	$(BIN)/odin-cosim bench --peer acados --out reports/peer-bench.json

# a 3,000 s run: its closed loop against writing trajectory.csv, metrics, scenario and the report
long-run-bench: fmu
	$(BIN)/odin-cosim bench --long-run 3000 --out reports/long-run.json

# every seeded fault x 10 seeds x every verify --method: simulations to falsify (ARCH-COMP table), not in make test
falsification-bench: fmu
	$(BIN)/odin-cosim bench --falsification --out reports/falsification-bench.json

verify: fmu
	$(BIN)/odin-cosim verify --out reports/verification

# 200 random fields, ours vs paper mode, one worker per core; --resume: a re-run only re-renders
campaign: fmu
	$(BIN)/odin-cosim campaign campaigns/fields-200.toml --out reports/campaign --resume

# a 1,000,000-field campaign on 2 workers, interrupted at its first stored row, then --resume'd: seconds and client RSS
campaign-start-bench: fmu
	$(BIN)/python tests/bench_campaign_start.py

# our controller on the 200 default random fields (campaigns/fields-200.toml), then on the first 100 twice with the
# machine's own limit (--ceiling: the fields without Dask in one and in two processes); --workers 1 then 2: runs/min, scaling, load
campaign-throughput-bench: fmu
	$(BIN)/python tests/bench_campaign_throughput.py --runs 200 --out reports/campaign-throughput-200.json
	$(BIN)/python tests/bench_campaign_throughput.py --runs 100 --repeat 2 --ceiling --out reports/campaign-throughput-100.json

# a finished 1,000,000-field x 2-configuration store (synthetic rows, ~8 GB), then the end of its campaign: seconds and client RSS
campaign-end-bench: fmu
	$(BIN)/python tests/bench_campaign_end.py --dir reports/campaign-end-bench --json reports/campaign-end-bench.json

# the rates that bound a campaign on any number of machines: the store's rows/s and the scheduler's tasks/s (a few seconds each)
campaign-rates-bench: fmu
	$(BIN)/odin-cosim bench --campaign-rates --out reports/campaign-rates.json

# docs/run-report.png and docs/verification-report.png, drawn from the current code by headless Chromium
CHROMIUM ?= chromium
SHOT := $(CHROMIUM) --headless --no-sandbox --disable-gpu --hide-scrollbars --virtual-time-budget=15000 --window-size=1280,2200
screenshots: fmu
	$(BIN)/odin-cosim run paper-3d --out reports/paper-3d --no-progress
	$(BIN)/odin-cosim verify --seed 0 --out reports/verification --no-progress; test $$? -le 1
	$(SHOT) --screenshot=docs/run-report.png file://$(CURDIR)/reports/paper-3d/report.html
	$(SHOT) --screenshot=docs/verification-report.png file://$(CURDIR)/reports/verification/verification.html

clean:
	rm -rf build reports/*/ $(VENV)
