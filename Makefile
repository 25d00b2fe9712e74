# The user's entry point. `make test` and `make demo` do all the set-up they need.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup test test-fast demo demo-quick lint format clean readme-walkthrough

setup: $(STAMP)

# The pinned CPU build of PyTorch goes in first: a plain `torch` requirement would
# otherwise pull a multi-GB CUDA build. The stamp makes a second `make setup` instant.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e ".[dev]"
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

# The main job: simulate, train the adaptive policy and its baselines, evaluate, report.
demo: $(STAMP)
	$(BIN)/vsvio demo --out demo_out

demo-quick: $(STAMP)
	$(BIN)/vsvio demo --quick --out demo_quick --force

# Every README command, in order, in a fresh clone of HEAD (hours; not in `make test`).
WALK ?= /tmp/vsvio-walkthrough
readme-walkthrough: $(STAMP)
	rm -rf $(WALK) && git clone -q . $(WALK)
	$(BIN)/python tests/readme_walkthrough.py --clone $(WALK) --report walkthrough.json

lint: $(STAMP)
	$(BIN)/ruff check src tests bench
	$(BIN)/ruff format --check src tests bench

format: $(STAMP)
	$(BIN)/ruff format src tests bench
	$(BIN)/ruff check --fix src tests bench

clean:
	rm -rf $(VENV) build dist src/*.egg-info .pytest_cache demo_out demo_quick
