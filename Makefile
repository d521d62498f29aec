# The two commands of the README: `make run` and `make test`.
# Both create .venv (Python 3.11) on first use and install everything into it.

PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
RUN_CONFIG ?= config/default.yaml
RUN_OUT ?= runs/default

.PHONY: run test venv clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py package.xml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps -e .
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/raed cell --config $(RUN_CONFIG) --out $(RUN_OUT) --resume

test: $(STAMP)
	$(BIN)/python -m pytest

clean:
	rm -rf $(VENV) build install log .pytest_cache
