# dgmrl-sumo. `make install` then `make test`. Every target runs inside .venv.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
# CPU build by default (fast, small). For a CUDA GPU: make install TORCH_SPEC=torch
TORCH_SPEC ?= torch==2.13.0
SCEN ?= left_turn
ALGO ?= dgmrl
SEED ?= 0
STEPS ?=
OUT ?=
RESUME ?=
DEVICE ?= auto
EPISODES ?= 200
SET ?=
PYTEST_ARGS ?=

TRAIN_ARGS := --scenario $(SCEN) --algo $(ALGO) --seed $(SEED) --device $(DEVICE) \
	$(if $(STEPS),--steps $(STEPS)) $(if $(OUT),--out $(OUT)) $(if $(RESUME),--resume) \
	$(foreach s,$(SET),--set $(s))

.PHONY: install test nets lint train demos prior bench plot perf render clean

install: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "$(TORCH_SPEC)"
	$(PY) -m pip install --quiet -e ".[dev]"
	$(PY) -c "import libsumo, torch, gymnasium, dgmrl_sumo; print('installed: torch', torch.__version__)"
	touch $@

test: install
	$(PY) -m pytest -n 2 $(PYTEST_ARGS)

nets: install
	$(PY) -m dgmrl_sumo nets

lint: install
	$(PY) -m ruff check dgmrl_sumo tests

train: install
	$(PY) -m dgmrl_sumo train $(TRAIN_ARGS)

demos: install
	$(PY) -m dgmrl_sumo demos --scenario $(SCEN)

prior: install
	$(PY) -m dgmrl_sumo prior --scenario $(SCEN)

bench: install
	$(PY) -m dgmrl_sumo bench --episodes $(EPISODES)

plot: install
	$(PY) -m dgmrl_sumo plot

perf: install
	$(PY) -m dgmrl_sumo perf

render: install
	$(PY) -m dgmrl_sumo render --scenario $(SCEN) --policy expert --out results/$(SCEN)_expert.gif

clean:
	rm -rf .pytest_cache .ruff_cache build *.egg-info
