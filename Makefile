# Two entry points: `make tune` (main job on the default config) and `make test` (the whole suite).
# `make test-fast` is the inner loop of development (README, "Developing").
# Each bootstraps .venv on first use; the stamp makes it idempotent.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CONFIG ?= configs/quick.toml

.PHONY: tune test test-fast lint venv notebook claims robust robust-compare configs algorithm-tables docs-tables constraints clean-venv

# The pinned set (constraints.txt): every dependency of '.[dev]', transitive ones included.
$(STAMP): pyproject.toml constraints.txt
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

tune: $(STAMP)
	$(BIN)/tune --config $(CONFIG)

test: $(STAMP)
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests
	$(BIN)/python -m pytest

# The inner loop: lint, then the tests that start no child process and no Dask cluster and are not
# marked slow (pyproject.toml declares the marks).
FAST := not subprocess and not cluster and not slow
test-fast: $(STAMP)
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests
	$(BIN)/python -m pytest -m "$(FAST)"

# JupyterLab on notebooks/ (the `notebook` extra, installed on first use).
notebook: $(STAMP)
	$(BIN)/python -c "import jupyterlab" 2>/dev/null || $(BIN)/python -m pip install -q -e '.[dev,notebook]'
	$(BIN)/jupyter lab --notebook-dir=notebooks

# The docs' tables are made by the targets below from runs of today's code: each writes the
# raw rows of its runs under docs/data/ and `tune tables` renders them into the docs.
CLAIM_SEEDS := 1 2 3
CLAIM_FAMILIES := asmc smc sta lqr lqr-cholesky sf
# The --set options of family $$c, in the shell (lqr-cholesky: lqr with Q = L L^T).
SETS = sets="--set controller.name=$$c"; [ $$c = lqr-cholesky ] && \
  sets="--set controller.name=lqr --set controller.weights=cholesky";
PLANTS_CFG := dipc:configs/quick.toml cartpole:configs/cartpole.toml

# docs/claims.md: every family on the DIPC and the cart-pole, search seeds 1..3, each config's
# budget (P = 100, 100 generations), then one comparison per plant (20 held-out disturbances).
claims: $(STAMP)
	@echo "make claims: 36 searches and 2 comparisons, about 15 minutes on two cores"
	rm -rf runs/claims_*
	for pc in $(PLANTS_CFG); do plant=$${pc%%:*}; cfg=$${pc#*:}; \
	  for seed in $(CLAIM_SEEDS); do for c in $(CLAIM_FAMILIES); do $(SETS) \
	    $(BIN)/tune --config $$cfg $$sets --set algorithm.seed=$$seed \
	      --run-id claims_$${plant}_$${c}_s$$seed --quiet || exit 1; \
	  done; done; \
	  $(BIN)/tune compare $$(for s in $(CLAIM_SEEDS); do for c in $(CLAIM_FAMILIES); do \
	    echo runs/claims_$${plant}_$${c}_s$$s; done; done) --holdout 20 \
	    --out runs/claims_$$plant --data docs/data/claims_$$plant || exit 1; \
	  cp runs/claims_$$plant/fronts.png docs/figures/claims_$${plant}_fronts.png; \
	  cp runs/claims_$$plant/claims_knee.png docs/figures/claims_$${plant}_knee.png; \
	done
	$(BIN)/tune tables

# docs/robust.md, its study: the ASMC tuned on robust.toml's 8 mismatched scenarios and on the
# nominal one, each validated on the same 1,000 held-out scenarios, on the ideal loop and on a
# hardware-like one.
DIPC_MISMATCH := --set scenario.perturbation.m1=0.2 --set scenario.perturbation.m2=0.2 \
  --set scenario.perturbation.m3=0.2 --set scenario.perturbation.l2=0.2 \
  --set scenario.perturbation.l3=0.2 --set "scenario.initial.half_widths=[0.05,0,0.05,0,0,0]"
CARTPOLE_MISMATCH := --set scenario.perturbation.m_cart=0.2 --set scenario.perturbation.m_pole=0.2 \
  --set scenario.perturbation.l=0.2 --set "scenario.initial.half_widths=[0.05,0,0,0]"
DIPC_HARDWARE := --set controller.saturation=100 --set controller.period=0.002 \
  --set "scenario.noise.state_std=[0.001,0.01,0.001,0.01,0.001,0.01]" \
  --set "scenario.noise.acceleration_std=[0.1,0.1,0.1]"
CARTPOLE_HARDWARE := --set controller.saturation=100 --set controller.period=0.002 \
  --set "scenario.noise.state_std=[0.001,0.01,0.001,0.01]" \
  --set "scenario.noise.acceleration_std=[0.1,0.1]"
NOMINAL_OF_ROBUST := --set scenario.count=1 --set "scenario.perturbation={}" \
  --set "scenario.initial.half_widths=[0,0,0,0,0,0]"
robust: $(STAMP)
	@echo "make robust: 2 searches and 4 validations on 1,000 scenarios, about 4 minutes on two cores"
	rm -rf runs/study_robust runs/study_nominal docs/data/robust
	$(BIN)/tune --config configs/robust.toml --run-id study_robust --quiet
	$(BIN)/tune --config configs/robust.toml --run-id study_nominal --quiet $(NOMINAL_OF_ROBUST)
	$(BIN)/tune validate runs/study_robust --data docs/data/robust --loop ideal
	$(BIN)/tune validate runs/study_nominal $(DIPC_MISMATCH) --data docs/data/robust --loop ideal
	$(BIN)/tune validate runs/study_robust $(DIPC_HARDWARE) --data docs/data/robust --loop hardware
	$(BIN)/tune validate runs/study_nominal $(DIPC_MISMATCH) $(DIPC_HARDWARE) \
	  --data docs/data/robust --loop hardware
	$(BIN)/tune tables

# docs/robust.md, the comparison: every family tuned on 8 mismatched scenarios of each plant
# (robust.toml, cartpole_robust.toml), seeds 1..3, at the tightest rung of the settling band's
# ladder (declared here, before any run) at which search seed 1 of some family finds a
# feasible design; then the knee and compromise of every robust run and of every run of
# `make claims` (the nominal tuning) validated on the same 1,000 held-out mismatched scenarios
# of the plant, at that band, on the ideal loop and on a hardware-like one.  Needs `make
# claims` first.  A complete run of the same name is kept (made by this target: its config is
# its name's); ROBUST_PLANTS picks the plants.
RUNGS := 0.1 0.15 0.25
ROBUST_PLANTS ?= dipc cartpole
FEASIBLE = $(BIN)/python -c "import sys, pandas as pd; \
  sys.exit(0 if any(len(pd.read_parquet(f)) for f in sys.argv[1:]) else 1)"
# Robust run $$run of family $$c, seed $$seed, band $$rung on config $$cfg (kept if complete).
ROBUST_RUN = grep -qs '"status": "complete"' runs/$$run/manifest.json || { rm -rf runs/$$run; \
  $(BIN)/tune --config $$cfg $$sets --set algorithm.seed=$$seed \
    --set scenario.settle_band=$$rung --set constraints.final_error_max=$$rung \
    --run-id $$run --quiet || exit 1; }
robust-compare: $(STAMP)
	@echo "make robust-compare: per plant 6 searches a rung tried (up to 3), 12 more at the chosen \
	rung, a comparison and 144 validations on 1,000 scenarios; about 40 to 60 minutes a plant"
	@for plant in $(ROBUST_PLANTS); do for s in $(CLAIM_SEEDS); do for c in $(CLAIM_FAMILIES); do \
	  [ -f runs/claims_$${plant}_$${c}_s$$s/manifest.json ] || { echo "make robust-compare \
	validates the nominal runs of make claims: run make claims first \
	(runs/claims_$${plant}_$${c}_s$$s is missing)"; exit 1; }; done; done; done
	for plant in $(ROBUST_PLANTS); do chosen=; tried=; \
	  case $$plant in dipc) cfg=configs/robust.toml; mm='$(DIPC_MISMATCH)'; hw='$(DIPC_HARDWARE)';; \
	    cartpole) cfg=configs/cartpole_robust.toml; mm='$(CARTPOLE_MISMATCH)'; \
	      hw='$(CARTPOLE_HARDWARE)';; esac; \
	  for rung in $(RUNGS); do tried="$$tried $$rung"; seed=1; \
	    for c in $(CLAIM_FAMILIES); do $(SETS) run=robust_$${plant}_$${c}_r$${rung}_s1; \
	      $(ROBUST_RUN); done; \
	    if $(FEASIBLE) runs/robust_$${plant}_*_r$${rung}_s1/pareto.parquet; then chosen=$$rung; break; fi; \
	  done; \
	  [ -n "$$chosen" ] || { echo "no family feasible at any rung on $$plant"; exit 1; }; \
	  rung=$$chosen; \
	  for seed in 2 3; do for c in $(CLAIM_FAMILIES); do $(SETS) \
	    run=robust_$${plant}_$${c}_r$${rung}_s$$seed; $(ROBUST_RUN); done; done; \
	  data=docs/data/robust_$$plant; rm -rf $$data; mkdir -p $$data; \
	  printf 'rung,tried\n' > $$data/rungs.csv; \
	  for r in $$tried; do printf '%s,%s\n' $$r $$([ $$r = $$chosen ] && echo chosen || echo infeasible) >> $$data/rungs.csv; done; \
	  robust=$$(for s in $(CLAIM_SEEDS); do for c in $(CLAIM_FAMILIES); do \
	    echo runs/robust_$${plant}_$${c}_r$${chosen}_s$$s; done; done); \
	  $(BIN)/tune compare $$robust --holdout 20 --out runs/robust_$$plant --data $$data || exit 1; \
	  cp runs/robust_$$plant/fronts.png docs/figures/robust_$${plant}_fronts.png; \
	  band="--set scenario.settle_band=$$chosen --set constraints.final_error_max=$$chosen"; \
	  for run in $$robust; do $(FEASIBLE) $$run/pareto.parquet || continue; \
	    eval $(BIN)/tune validate $$run --data $$data --loop ideal || exit 1; \
	    eval $(BIN)/tune validate $$run $$hw --data $$data --loop hardware || exit 1; \
	  done; \
	  for s in $(CLAIM_SEEDS); do for c in $(CLAIM_FAMILIES); do run=runs/claims_$${plant}_$${c}_s$$s; \
	    $(FEASIBLE) $$run/pareto.parquet || continue; \
	    eval $(BIN)/tune validate $$run $$mm $$band --data $$data --loop ideal || exit 1; \
	    eval $(BIN)/tune validate $$run $$mm $$band $$hw --data $$data --loop hardware || exit 1; \
	  done; done; \
	done
	$(BIN)/tune tables

# Every shipped config at its own budget, one run each (seed 1), recorded for docs/plants.md's
# zoo, README's table of configs and README's full-run time (paper.toml: P = 300, 7000
# generations).
SHIPPED := quick dipc cartpole tipc crane furuta robust cartpole_robust paper
configs: $(STAMP)
	@echo "make configs: 9 searches at their own budgets, about 15 minutes on two cores (paper.toml: 10 to 13)"
	for c in $(SHIPPED); do rm -rf runs/configs_$$c; \
	  $(BIN)/tune --config configs/$$c.toml --run-id configs_$$c --quiet || exit 1; done
	$(BIN)/tune tables --record docs/data/configs $(foreach c,$(SHIPPED),runs/configs_$(c))
	$(BIN)/tune tables

# docs/algorithm.md's tables: the IGD of the search on pymoo's ZDT1, ZDT2 and DTLZ2 (every
# setting, seeds 1..5), and three studies of quick.toml: MATLAB's operators against SBX/PM and
# gamultiobj against nsga2 (10 seeds each), the initial sampling by the zero-dynamics margin
# (3 seeds).
STUDY = $(BIN)/tune study configs/quick.toml --quiet
algorithm-tables: $(STAMP)
	@echo "make algorithm-tables: 90 runs on pymoo's problems and 62 searches of quick.toml, about 25 minutes on two cores"
	rm -rf runs/study_operators runs/study_variants runs/study_sampling docs/data/benchmarks \
	  docs/data/study_operators docs/data/study_variants docs/data/study_sampling
	$(BIN)/python -m smctune.reports.benchmark_rows --data docs/data/benchmarks --seeds 5
	$(STUDY) --seeds 10 --vary algorithm.operators=matlab,matlab-scaled,sbx-pm \
	  --run-id study_operators --data docs/data/study_operators
	$(STUDY) --seeds 10 --vary algorithm.variant=gamultiobj,nsga2 \
	  --run-id study_variants --data docs/data/study_variants
	$(STUDY) --seeds 3 --vary algorithm.sampling=uniform,linearised \
	  --vary constraints.zero_dynamics_margin=0.1,0.5 --run-id study_sampling \
	  --data docs/data/study_sampling
	cp runs/study_operators/report/study.png docs/figures/study_operators.png
	cp runs/study_variants/report/study.png docs/figures/study_variants.png
	$(BIN)/tune tables

# Every docs table from its rows under docs/data/ (no run).
docs-tables: $(STAMP)
	$(BIN)/tune tables

lint: $(STAMP)
	$(BIN)/ruff check --fix src tests
	$(BIN)/ruff format src tests

clean-venv:
	rm -rf $(VENV)

# Regenerate constraints.txt: the newest versions within pyproject.toml's ranges, resolved in a
# fresh venv of $(PY) (3.11 is the pinned interpreter), keeping the file's header comment.
constraints:
	rm -rf .venv-pins
	$(PY) -m venv .venv-pins
	.venv-pins/bin/python -m pip install -q --upgrade pip
	.venv-pins/bin/python -m pip install -q -e '.[dev]'
	{ grep '^#' constraints.txt; .venv-pins/bin/python -m pip freeze --exclude-editable; } \
	  > constraints.txt.new
	mv constraints.txt.new constraints.txt
	rm -rf .venv-pins
