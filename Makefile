# Two entry points on a fresh machine (Python 3.11 + pip): `make demo` and `make test`.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench figures clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# torch is pre-installed at the version that has a small CPU wheel on this machine's local index;
# pyproject.toml only sets a lower bound.
$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install -q "torch==2.13.0" || $(BIN)/python -m pip install -q "torch>=2.2"
	$(BIN)/python -m pip install -q -e ".[plot,train,dev]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/nms-gym demo --out demo_out

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -n 2 -q

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_body.py
	$(BIN)/python benchmarks/bench_env.py

figures: $(STAMP)
	$(BIN)/nms-gym reproduce --out docs/figures

clean:
	rm -rf $(VENV) demo_out .pytest_cache .ruff_cache
