# Two entry points on a fresh machine (Python 3.11 + pip): `make demo` and `make test`.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-rllib lint docs bench figures walk results dbs-results walk-results clean clean-cache venv-myosuite

$(BIN)/python:
	$(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# torch is pre-installed at the version that has a small CPU wheel on this machine's local index;
# pyproject.toml only sets a lower bound.
$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install -q "torch==2.13.0" || $(BIN)/python -m pip install -q "torch>=2.2"
	# [ecosystem] = plot, train, dev + TorchRL and rl_zoo3, so that tests/test_ecosystem.py runs every client here
	$(BIN)/python -m pip install -q -e ".[ecosystem]"
	$(BIN)/nms-gym warmup --quiet  # numba compiles the kernels once here (2-3 min), not in each test worker
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/nms-gym demo --out demo_out
	$(BIN)/python agents/train.py configs/agents/ppo_walk_demo.toml --out demo_out/walk_training --force --no-progress-bar

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -n 2 -q

# Ray RLlib pins its own gymnasium release, so it gets its own venv (docs/rllib.md); about 6 min on 2 cores.
RLLIB_VENV := .venv-rllib
$(RLLIB_VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(RLLIB_VENV) || python3 -m venv $(RLLIB_VENV)
	$(RLLIB_VENV)/bin/python -m pip install -q --upgrade pip
	$(RLLIB_VENV)/bin/python -m pip install -q "torch==2.13.0" || $(RLLIB_VENV)/bin/python -m pip install -q "torch>=2.2"
	$(RLLIB_VENV)/bin/python -m pip install -q -e ".[rllib,plot,train,dev]"
	$(RLLIB_VENV)/bin/nms-gym warmup --quiet
	touch $@

test-rllib: $(RLLIB_VENV)/.installed
	$(RLLIB_VENV)/bin/python -m pytest -n 2 -q tests/test_rllib.py tests/test_ecosystem.py tests/test_vector.py \
	  tests/test_golden.py tests/test_envs.py -k "not test_envs or checkers or determinism"

lint: $(STAMP)
	$(BIN)/ruff check .

# The documentation site (MkDocs Material + mkdocstrings: the pages of docs/ and the API from the docstrings) into
# site/; strict, so a warning fails it (tests/test_docs_site.py builds it in `make test` too).
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

# MyoSuite (myoLegWalk-v0, the walker benchmark's second peer) requires gymnasium < 1.3: its own environment
MYO_VENV := .venv-myosuite
venv-myosuite: $(MYO_VENV)/.installed
$(MYO_VENV)/.installed:
	$(PYTHON) -m venv $(MYO_VENV) || python3 -m venv $(MYO_VENV)
	$(MYO_VENV)/bin/python -m pip install -q --upgrade pip
	$(MYO_VENV)/bin/python -m pip install -q "myosuite>=3.0"
	touch $@

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_body.py
	$(BIN)/python benchmarks/bench_env.py
	$(BIN)/python benchmarks/bench_walk.py

figures: $(STAMP)
	$(BIN)/nms-gym reproduce --out docs/figures

# The walker (issue 14): 60 s walk, lowest aid, pushes, speed-from-command sweep -> docs/walk (about 20 s)
walk: $(STAMP)
	$(BIN)/nms-gym walk --out docs/walk

# The README results: PPO (and SAC) over 3 seeds on the healthy and PD variants, then the table.
SEEDS ?= 0 1 2
results: $(STAMP)
	for env in HipSwing-v1 HipSwing-PD-mild-v1 HipSwing-PD-moderate-v1 HipSwing-PD-severe-v1; do for s in $(SEEDS); do \
	  $(BIN)/python agents/train.py configs/agents/ppo_hip_swing.toml --out runs/ppo/$$env/seed$$s --force --no-progress-bar \
	    --set seed=$$s --set env_id=\"nms_gym/$$env\" || exit 1; done; done
	for env in HipSwing-v1 HipSwing-PD-moderate-v1; do for s in $(SEEDS); do \
	  $(BIN)/python agents/train.py configs/agents/sac_hip_swing.toml --out runs/sac/$$env/seed$$s --force --no-progress-bar \
	    --set seed=$$s --set env_id=\"nms_gym/$$env\" || exit 1; done; done
	for s in $(SEEDS); do \
	  $(BIN)/python agents/train.py configs/agents/ppo_hip_swing.toml --out runs/ppo1m/HipSwing-PD-moderate-v1/seed$$s --force \
	    --no-progress-bar --set seed=$$s --set env_id=\"nms_gym/HipSwing-PD-moderate-v1\" --set total_timesteps=1000000 \
	    --set eval_freq=100000 || exit 1; done
	$(BIN)/python agents/results.py runs --out docs/results

# The README's DBS-v1 agents: PPO over 3 seeds x 1.5 M steps (about 6 min each here), then the table with every
# baseline (docs/dbs_agents).
dbs-results: $(STAMP)
	for s in $(SEEDS); do \
	  $(BIN)/python agents/train.py configs/agents/ppo_dbs.toml --out runs/dbs/ppo/DBS-v1/seed$$s --force --no-progress-bar \
	    --set seed=$$s || exit 1; done
	$(BIN)/python agents/results.py runs/dbs --out docs/dbs_agents

# The README's Walk-v0 agents: PPO shared / per-leg, 3 seeds x 3 M steps (about 10.5 min each, two at a time on 2
# cores), then the 60-s evaluations at aid 0.3-0 (docs/walk_agents)
walk-results: $(STAMP)
	for cfg in ppo_walk ppo_walk_per_leg; do for s in $(SEEDS); do \
	  $(BIN)/python agents/train.py configs/agents/$$cfg.toml --out runs/walk3m/$$cfg/seed$$s --force --no-progress-bar \
	    --set seed=$$s --set total_timesteps=3000000 --set eval_freq=200000 || exit 1; done; done
	$(BIN)/python agents/walk_results.py runs/walk3m/ppo_walk runs/walk3m/ppo_walk_per_leg --out docs/walk_agents \
	  --aids 0.3 0.25 0.2 0.15
	$(BIN)/python agents/walk_results.py runs/walk3m/ppo_walk_per_leg runs/walk3m/ppo_walk --out docs/walk_agents/low_aid \
	  --aids 0.1 0.05 0.0

clean: clean-cache
	rm -rf $(VENV) $(RLLIB_VENV) $(MYO_VENV) demo_out .pytest_cache .ruff_cache

# numba's cache is keyed on the package's sources (nms_gym/_compile.py: a folder per source version), so an edit
# can no longer run stale compiled code; this removes every cached kernel (all versions).
clean-cache:
	find nms_gym -name '*.nbi' -delete -o -name '*.nbc' -delete
