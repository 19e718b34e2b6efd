# Two commands: `make demo` and `make test`. Both create .venv when missing.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
TEST_STAMP := $(VENV)/.installed-test
MUTATION_STAMP := $(VENV)/.installed-mutation

.PHONY: demo test lint typecheck format clean docs docs-results docs-figures mutation

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(TEST_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[test,robots,bench]"
	touch $(STAMP) $@

demo: $(STAMP)
	MPLBACKEND=Agg $(BIN)/scilc reproduce --out results --force

# Refresh the figures the README and the docs show (from a full reproduce run,
# and a 15-iteration Panda run for its animation)
docs-figures: demo
	mkdir -p docs/figures
	cp results/fig4_sim2_tracking.png results/fig5_sim2_force.png results/convergence.png docs/figures/
	MPLBACKEND=Agg $(BIN)/python -c "from scilc_drake.studies.plots import warps_figure; warps_figure('docs/figures/warps.png')"
	MPLBACKEND=Agg $(BIN)/scilc plot results/sim2_impedance-inverse_stretch --out docs/figures/run_sim2.png --force
	MPLBACKEND=Agg $(BIN)/scilc plot results/sim2_impedance-inverse_stretch --animation docs/figures/convergence_sim2.gif --force
	MPLBACKEND=Agg DRAKE_ALLOW_NETWORK=package_map $(BIN)/scilc sim2 --scenario panda_circle --iterations 15 --out results/panda_circle --force --quiet
	MPLBACKEND=Agg $(BIN)/scilc plot results/panda_circle --animation docs/figures/convergence_panda.gif --force

# The suite on two workers (pytest-xdist): the tests of one group
# (tests/conftest.py, XDIST_GROUPS) run on one worker, one after another.
# TEST_WORKERS=1 runs it all in one process.
TEST_WORKERS ?= 2
# one BLAS thread a worker (tests/conftest.py says why)
PYTEST := MPLBACKEND=Agg DRAKE_ALLOW_NETWORK=package_map OPENBLAS_NUM_THREADS=1 \
	OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 $(BIN)/python -m pytest -q

test: $(TEST_STAMP)
	bash scripts/ensure-chromium.sh
ifeq ($(TEST_WORKERS),1)
	$(PYTEST)
else
	$(PYTEST) -n $(TEST_WORKERS) --dist loadgroup
endif

# The documentation site (docs/, Sphinx): warnings are errors, every
# cross-reference must resolve (-W -n)
DOCS_STAMP := $(VENV)/.installed-docs

$(DOCS_STAMP): pyproject.toml $(TEST_STAMP)
	$(BIN)/python -m pip install --quiet -e ".[test,robots,bench,docs]"
	touch $@

# Run the shipped sweeps and publish their reports as the docs' results pages
# (scripts/docs_results.py; NAMES="model_laws pace_warps" for some)
docs-results: $(TEST_STAMP)
	MPLBACKEND=Agg DRAKE_ALLOW_NETWORK=package_map $(BIN)/python scripts/docs_results.py --run $(NAMES)

docs: $(DOCS_STAMP)
	MPLBACKEND=Agg DRAKE_ALLOW_NETWORK=package_map $(BIN)/python -m sphinx -W -n --keep-going -q -b html docs docs/_build/html

# Mutation testing (mutmut 3) of one package, not part of `make test`:
# make mutation [PACKAGE=core|systems|lcm|analysis|hardware|learn] [ONLY=glob] [MUTMUT="run --max-children 1"]
# (MUTMUT="results" lists the surviving mutants, MUTMUT="show NAME" one of them,
# MUTMUT=score the last run's score)
PACKAGE ?= core
MUTMUT ?= run

$(MUTATION_STAMP): pyproject.toml $(TEST_STAMP)
	$(BIN)/python -m pip install --quiet -e ".[test,robots,bench,mutation]"
	touch $@

mutation: $(MUTATION_STAMP)
	MPLBACKEND=Agg DRAKE_ALLOW_NETWORK=package_map OPENBLAS_NUM_THREADS=1 \
		OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 $(BIN)/python scripts/mutation.py \
		--package $(PACKAGE) $(if $(ONLY),--only '$(ONLY)') $(MUTMUT)

lint: $(TEST_STAMP)
	$(BIN)/ruff format --check . && $(BIN)/ruff check .

# mypy as pyproject.toml's [tool.mypy] sets it: strict on scilc_drake/core/
typecheck: $(TEST_STAMP)
	$(BIN)/mypy

format: $(TEST_STAMP)
	$(BIN)/ruff format . && $(BIN)/ruff check --fix .

clean:
	rm -rf $(VENV) results .pytest_cache
