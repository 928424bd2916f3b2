# pictl: every target sets up .venv itself (python3 >= 3.11 needed on PATH).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: test lint demo bench docs clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q -p no:cacheprovider

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy pictl solvers

demo: $(STAMP)
	$(VENV)/bin/pictl reproduce --out report
	@echo "report written to report/report.md"

bench: $(STAMP)
	$(PY) bench/run.py

# The documentation site: API reference, gallery (every example executed), math and architecture
# pages; warnings are errors. Installs the `docs` extra into .venv once (DOCSTAMP).
DOCSTAMP := $(VENV)/.installed-docs

$(DOCSTAMP): $(STAMP)
	$(PY) -m pip install -q -e '.[test,docs]'
	touch $(DOCSTAMP)

docs: $(DOCSTAMP)
	rm -rf docs/_build docs/generated docs/auto_examples docs/sg_execution_times.rst
	MPLBACKEND=Agg $(PY) -m sphinx -b html -W --keep-going -q docs docs/_build/html
	@echo "documentation written to docs/_build/html/index.html"

clean:
	rm -rf $(VENV) report .pytest_cache .mypy_cache .ruff_cache build *.egg-info docs/_build docs/generated \
		docs/auto_examples docs/sg_execution_times.rst
