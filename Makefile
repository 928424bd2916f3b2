# pictl: every target sets up .venv itself (python3 >= 3.11 needed on PATH).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: test lint demo bench clean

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

clean:
	rm -rf $(VENV) report .pytest_cache .mypy_cache .ruff_cache build *.egg-info
