# Two commands do all the set-up on a fresh clone (Python >= 3.11 on PATH as python3):
#   make reproduce   create .venv, install quadsim, reproduce the seed report into out/reproduce
#   make test        the same, plus the docs, rl, sweep and view extras and test tools; lint, test
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# quadsim and what it needs to run; then the sweep extra (Dask, pyarrow), the view extra
# (imageio-ffmpeg and plotly: quadsim animate's .mp4, quadsim report), the rl extra (Gymnasium),
# the docs extra (pdoc: make api) and the test tools.
# Two steps, so that `make reproduce` waits only for the first.
STAMP := $(VENV)/.installed
FULL_STAMP := $(VENV)/.installed-sweep-test
# uv (from PyPI, put in the venv by the venv's own pip) installs the rest: cold, the extras
# took it about 6 s where pip took 40 s on this project's 2-core hosts. It writes no bytecode;
# what the compile imports writes its bytecode then. The compiler's packages, at the bounds
# pyproject.toml gives them, go in first, so that the seed's loop (20-30 s) compiles while
# the rest installs; then the other examples' variants (anything beyond the seed's model, the
# quaternion body) compile, so that no example's first run waits for a compile.
UV := $(BIN)/uv
PIP := $(UV) pip install --quiet --python $(BIN)/python
JIT_DEPS := $(shell grep -oE '"(numpy|numba)>=[^"]*"' pyproject.toml)
# What make runs writes the bytecode of the modules it imports even where the environment says
# not to (as on this project's hosts): without it, every later run would compile them again.
unexport PYTHONDONTWRITEBYTECODE

.PHONY: reproduce test lint faults bench figures schema api docs clean

# Both stamps begin the same: the venv, uv in it, the compiler's packages. The venv is made
# without pip (its ensurepip took 7 s of a cold `make reproduce`, and uv installs everything):
# the Python that makes it puts uv into it with its own pip (22.3 or later: `pip --python`),
# or, without one, the venv gets pip after all (`.venv/bin/python -m ensurepip` gives a venv
# made here its pip).
define venv_with_compiler
	test -x $(BIN)/python || $(PYTHON) -m venv --without-pip $(VENV)
	test -x $(UV) || $(PYTHON) -m pip --python $(BIN)/python install --quiet 'uv>=0.5' 2>/dev/null \
	  || { $(BIN)/python -m ensurepip --default-pip >/dev/null \
	       && $(BIN)/python -m pip install --quiet 'uv>=0.5'; }
	$(PIP) $(JIT_DEPS)
endef
WARMUP := PYTHONPATH=src $(BIN)/python -m quadsim warmup

# The seed's loop compiles alone first: the other variants share the functions it compiles
# (compiled once each, then loaded from the cache), which two compiles at once would both build.
# Then the two other variants of the examples, one on each core (measured from an empty
# cache: 10 s each alone after the seed's 32 s, 13 s for both at once).
$(STAMP): pyproject.toml
	$(venv_with_compiler)
	$(WARMUP) seed >/dev/null & warm=$$!; \
	$(PIP) -e .; installed=$$?; wait $$warm && test $$installed = 0
	$(WARMUP) any-option >/dev/null & more=$$!; \
	$(WARMUP) quaternion >/dev/null && wait $$more
	touch $(STAMP)

# tests/test_allan.py checks quadsim's Allan deviation against allantools' (a test tool, so
# not in pyproject.toml's extras): without its own requirements, numpydoc and Sphinx for its
# docs; what it runs on (numpy, scipy) is there.
ALLANTOOLS := 'allantools>=2019.9'

# While the seed's loop compiles, the other core collects the tests: the bytecode of the test
# modules and of what they import is written then, not by both test processes at once at the
# start of `make test` (15 s there, cold; 6 s warm). What it reports, the test run reports.
COLLECT := $(BIN)/python -m pytest --collect-only -q

# Everything `make reproduce` installs and compiles, the extras, the seed's batch loop and the
# batch loop of any option (the example sweeps'), and the sensing loop. The sensing loop, the
# longest (59 s after the seed's, from an empty cache, on a CI host), compiles on one core
# while the other examples' variants compile on the other (39 s, then the batch loop's 12 s).
$(FULL_STAMP): pyproject.toml
	$(venv_with_compiler)
	$(WARMUP) seed >/dev/null & warm=$$!; \
	$(PIP) -e '.[docs,logs,rl,sweep,test,view]' && $(PIP) --no-deps $(ALLANTOOLS); \
	installed=$$?; test $$installed = 0 && { $(COLLECT) >/dev/null || true; }; \
	wait $$warm && test $$installed = 0
	$(WARMUP) sensors >/dev/null & more=$$!; \
	$(WARMUP) any-option quaternion seed-batch any-option-batch >/dev/null && wait $$more
	touch $(STAMP) $(FULL_STAMP)

reproduce: $(STAMP)
	$(BIN)/quadsim reproduce --out out/reproduce

lint: $(FULL_STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports

# Two test processes, one file each at a time: most of a cold run is numba compiling
# kernels, which runs on one core per process. The files go out in the order collected,
# the slowest first (tests/conftest.py), so that neither process idles at the end.
test: lint
	$(BIN)/python -m pytest -n 2 --dist loadfile --no-loadscope-reorder

# The fault check (docs/testing.md): each deliberate fault of faults/*.toml applied alone to a
# copy of the package, its tests run with an empty compile cache; fails if one survives. Slow
# (each fault compiles what its tests fly), so not part of `make test`.
faults: $(FULL_STAMP)
	$(BIN)/python faults/run.py

bench: $(FULL_STAMP)
	$(BIN)/python benchmarks/bench_seed_flight.py
	$(BIN)/python benchmarks/bench_model_options.py
	$(BIN)/python benchmarks/bench_batch.py
	$(BIN)/python benchmarks/bench_step.py
	$(BIN)/python benchmarks/bench_sweep.py
	$(BIN)/python benchmarks/bench_scenario_load.py

# Refresh the figures the README shows from a fresh reproduction.
figures: reproduce
	for preset in script report; do \
	  mkdir -p docs/figures/$$preset && cp out/reproduce/$$preset/*.png docs/figures/$$preset/; \
	done

# After a change to the scenario schema (src/quadsim/io/schema.py) or the sweep spec's keys
# (src/quadsim/sweep/data.py): write the key tables of docs/scenarios.md and docs/sweeps.md and
# the editors' JSON Schema anew (tests/test_schema.py checks them).
schema: $(STAMP)
	$(BIN)/python -c "from quadsim.io import doc_tables; doc_tables.update_doc('docs/scenarios.md')"
	$(BIN)/python -c "from quadsim.io import doc_tables; from quadsim.sweep import data; \
		doc_tables.update_doc('docs/sweeps.md', data.DOC_TABLES)"
	$(BIN)/quadsim schema --out docs/scenario.schema.json

# The API reference of the public names (quadsim.__all__ and quadsim.envs) from their
# docstrings, by pdoc (the docs extra), into out/api (never committed): fails on a pdoc warning,
# a name without a docstring or a broken internal link (docs/api.md; tests/test_api_docs.py).
api: $(FULL_STAMP)
	$(BIN)/python tools/api_docs.py --out out/api

# Everything generated from the code: the schema's tables and JSON Schema, the generated part of
# docs/vehicles.md and docs/sensors.md after a change to a vehicle file (vehicle_data/;
# tests/test_vehicles.py checks it), and the API reference.
docs: schema api
	$(BIN)/python -c "from quadsim.report import vehicles; vehicles.update_doc('docs/vehicles.md'); vehicles.update_sensor_doc('docs/sensors.md')"

# Also the compiled machine code quadsim keeps in the package folder (quadsim cache).
clean:
	rm -rf out .pytest_cache .ruff_cache
	find src -name __pycache__ -type d -prune -exec rm -rf {} +
