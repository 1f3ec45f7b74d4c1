# Targets create .venv themselves when it is missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench lint tables gains blocks docs clean

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m hera_sym.cli.demo --out out

test: $(STAMP)
	$(BIN)/ruff check hera_sym hera_gains hera_study tests benchmarks tables docs
	$(BIN)/python tables/generate_uera.py --check
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/pip install -q -e '.[test,bench]'
	$(BIN)/python benchmarks/run.py

lint: $(STAMP)
	$(BIN)/ruff check hera_sym hera_gains hera_study tests benchmarks tables docs

# the documentation's measured blocks: the behaviour table (shipped scenarios), Table 3 (shipped
# campaign) and the shipped tuning with its validation (a test fails when one is stale)
blocks: $(STAMP)
	$(BIN)/python -m hera_sym.sim.behaviour --write docs/reference/controller.md
	$(BIN)/python -m hera_sym.campaigns.report --write docs/guide/montecarlo.md
	$(BIN)/python -m hera_sym.optimize.report --write docs/guide/tuning.md

# the documentation site, built offline with warnings as errors (its examples run)
docs: $(STAMP)
	$(BIN)/pip install -q -e '.[test,docs]'
	$(BIN)/python -m sphinx -q -E -W --keep-going -b html docs docs/_build/html

# the committed data chain, in dependency order: dataset -> envelope tables -> gain tables.
# No command writes into the repository unless told to: the folders are named here.
tables: $(STAMP)
	$(BIN)/python tables/generate_uera.py
	$(BIN)/hera-sym envelope --write-tables tables/uera
	$(BIN)/hera-sym gains --out tables/uera/gains

# a gain set and its plots to look at, outside the committed data
gains: $(STAMP)
	$(BIN)/hera-sym gains --out out/gains --plots out/gains_plots

clean:
	rm -rf out .pytest_cache
