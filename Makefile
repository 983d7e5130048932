# dgmrl-sumo. `make install` then `make test`. Every target runs inside .venv.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
# CPU build by default (fast, small). For a CUDA GPU: make install TORCH_SPEC=torch
TORCH_SPEC ?= torch==2.13.0
SCEN ?= left_turn
ALGO ?=                # train: the CLI's default (dgmrl_auto_gate, the best measured); dgmrl: the paper's
SEED ?= 0
STEPS ?=
OUT ?=
RESUME ?=
DEVICE ?= auto
EPISODES ?= 200
SHIFT ?= all           # bench-shift: shifts of experiments/shifts.yaml, e.g. SHIFT="denser aggressive"
SET ?=
PYTEST_ARGS ?=
# campaigns: CAMPAIGN is a name in experiments/campaigns/ (cpu, paper) or a yaml file
CAMPAIGN ?= cpu
PARALLEL ?= 1
BACKEND ?= local
ADDRESS ?=
STORAGE ?=
ONLY ?=                # campaign runs matching these patterns only, e.g. ONLY="left_turn/dgmrl/*"
REPRODUCE ?=           # 1: `make campaign` also trains the runs checkpoints/ holds already

TRAIN_ARGS := --scenario $(SCEN) $(if $(ALGO),--algo $(ALGO)) --seed $(SEED) --device $(DEVICE) \
	$(if $(STEPS),--steps $(STEPS)) $(if $(OUT),--out $(OUT)) $(if $(RESUME),--resume) \
	$(foreach s,$(SET),--set $(s))

CAMPAIGN_ARGS := $(CAMPAIGN) $(if $(STORAGE),--storage $(STORAGE)) $(foreach o,$(ONLY),--only $(o))
# --device only when DEVICE is given: otherwise the campaign file's own device
CAMPAIGN_RUN_ARGS := $(CAMPAIGN_ARGS) --parallel $(PARALLEL) --backend $(BACKEND) $(if $(ADDRESS),--address $(ADDRESS)) \
	$(if $(REPRODUCE),--reproduce) \
	$(if $(filter command line environment,$(origin DEVICE)),--device $(DEVICE))
# bench and plot read a campaign's runs too when CAMPAIGN is given on the command line
BENCH_CAMPAIGN := $(if $(filter command line environment,$(origin CAMPAIGN)),--campaign $(CAMPAIGN))
# bench-shift: 100 test episodes per cell unless EPISODES is given
SHIFT_EPISODES := $(if $(filter command line environment,$(origin EPISODES)),$(EPISODES),100)

.PHONY: install test test-fast nets lint train demos prior bench bench-shift plot perf soak render clean campaign campaign-status campaign-export gpu-check

install: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "$(TORCH_SPEC)"
	$(PY) -m pip install --quiet -e ".[dev]"
	$(PY) -c "import libsumo, torch, gymnasium, dgmrl_sumo; print('installed: torch', torch.__version__)"
	touch $@

# loadgroup: the tests of one xdist_group (the Ray clusters) run one after another, on one worker
test: install
	$(PY) -m pytest -n 2 --dist loadgroup $(PYTEST_ARGS)

# the edit loop: the tests not marked slow (none starts SUMO, trains or runs the CLI in a subprocess)
test-fast: install
	$(PY) -m pytest -n 2 -m "not slow" $(PYTEST_ARGS)

nets: install
	$(PY) -m dgmrl_sumo nets

lint: install
	$(PY) -m ruff check dgmrl_sumo tests

train: install
	$(PY) -m dgmrl_sumo train $(TRAIN_ARGS)

demos: install
	$(PY) -m dgmrl_sumo demos --scenario $(SCEN)

prior: install
	$(PY) -m dgmrl_sumo prior --scenario $(SCEN) $(if $(ALGO),--algo $(ALGO))

bench: install
	$(PY) -m dgmrl_sumo bench --episodes $(EPISODES) $(BENCH_CAMPAIGN)

bench-shift: install
	$(PY) -m dgmrl_sumo bench $(foreach s,$(SHIFT),--shift $(s)) --episodes $(SHIFT_EPISODES) $(BENCH_CAMPAIGN)

plot: install
	$(PY) -m dgmrl_sumo plot $(BENCH_CAMPAIGN)

campaign: install
	$(PY) -m dgmrl_sumo campaign run $(CAMPAIGN_RUN_ARGS)

campaign-status: install
	$(PY) -m dgmrl_sumo campaign status $(CAMPAIGN_ARGS)

campaign-export: install
	$(PY) -m dgmrl_sumo campaign export $(CAMPAIGN_ARGS)

perf: install
	$(PY) -m dgmrl_sumo perf

soak: install
	$(PY) -m dgmrl_sumo soak

# not after `install`: a GPU machine may reach no package registry. .venv's python if there, else python3
gpu-check:
	$(if $(wildcard $(PY)),$(PY),$(PYTHON)) -m dgmrl_sumo gpu-check $(if $(OUT),--out $(OUT))

render: install
	$(PY) -m dgmrl_sumo render --scenario $(SCEN) --policy expert --out results/$(SCEN)_expert.gif

clean:
	rm -rf .pytest_cache .ruff_cache build *.egg-info
