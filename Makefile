# kanoa: `make sweep` runs the bundled example sweep, `make test` the test suite, `make docs`
# builds the documentation site (docs/, mkdocs.yml) into site/. Each creates .venv and
# installs the pinned dependencies when they are missing.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
SWEEP ?= scaling.yaml

.PHONY: install test test-slow test-all mutants sweep report replay nightly bench reference docs lint clean

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[dev]'
	@touch $(STAMP)

install: $(STAMP)

# The suite on every core (pytest-xdist), without the slow end-to-end cases (marked
# `slow`: whole sweeps, CLI runs, dask); `make test-slow` runs only those, `make test-all`
# both. .ci/run runs both. Tests last from milliseconds to 15 s: with --dist worksteal an idle
# worker takes queued tests from a busy one rather than waiting at the end.
test: $(STAMP)
	$(BIN)/ruff check kanoa runner tests
	$(BIN)/python -m pytest -q -n auto --dist worksteal -m "not slow"

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --dist worksteal -m slow

test-all: test test-slow

# Mutation testing (mutmut, configured in pyproject.toml) on both cores, then the score per
# area (tests/mutation_score.py). Results stay in mutants/: a rerun tests only the mutants
# whose code or tests changed. `make mutants MUTANTS='kanoa.pareto.indicators.*'` runs some of them;
# `make mutants SAMPLE=300` a seeded uniform sample of 300 per area, scored with its interval
# (the first time, mutmut generates the mutants with a run over one function).
mutants: $(STAMP)
ifdef SAMPLE
	test -f mutants/mutmut-stats.json || HYPOTHESIS_PROFILE=ci $(BIN)/mutmut run --max-children 2 'kanoa.pareto.indicators.x_dominates__*'
	HYPOTHESIS_PROFILE=ci $(BIN)/mutmut run --max-children 2 $$($(BIN)/python tests/mutation_score.py --draw $(SAMPLE))
	$(BIN)/python tests/mutation_score.py --sample $(SAMPLE)
else
	HYPOTHESIS_PROFILE=ci $(BIN)/mutmut run --max-children 2 $(MUTANTS)
	$(BIN)/python tests/mutation_score.py
endif

lint: $(STAMP)
	$(BIN)/ruff check kanoa runner tests
	$(BIN)/ruff format --check kanoa runner tests

# The main job: `make sweep` runs sweeps/scaling.yaml; `make sweep SWEEP=smoke.yaml` another;
# `make sweep ONLY='chains-* hospital'` only the variants matching these globs.
sweep: $(STAMP)
	$(BIN)/kanoa sweep sweeps/$(SWEEP) $(foreach p,$(ONLY),--only '$(p)')

# `make report` reads the latest run of $(SWEEP); `make report RESULTS=dir-or-files` others.
RESULTS ?= $(lastword $(sort $(wildcard results/$(basename $(SWEEP))/*/)))
report: $(STAMP)
	@test -n "$(RESULTS)" || { echo "make report: no results of $(SWEEP) yet (run make sweep, or give RESULTS=...)" >&2; exit 2; }
	$(BIN)/kanoa report $(RESULTS)

# `make replay FILE=results/.../variant.mcap`: re-check the models and re-run the variant.
replay: $(STAMP)
	@test -n "$(FILE)" || { echo "make replay: give the run to replay, FILE=results/.../NAME.mcap" >&2; exit 2; }
	$(BIN)/kanoa replay $(FILE)

# Fixed sweep, figures appended to results/history.csv, exit 1 on a regression.
nightly: $(STAMP)
	$(BIN)/python -m runner.nightly

bench: $(STAMP)
	$(BIN)/python -m runner.bench

# All 290 (allocation, permutation) pairs of the original tool, under its semantics.
reference: $(STAMP)
	$(BIN)/python -m runner.reference

# The documentation site (mkdocs-material): README.md's pages in docs/, every command and
# example they show run by tests/test_docs.py.
docs: $(STAMP)
	$(BIN)/mkdocs build --strict --site-dir site

clean:
	rm -rf $(VENV) results mutants site .pytest_cache .ruff_cache .hypothesis *.egg-info
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
