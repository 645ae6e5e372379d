# jaxtyre: every target sets itself up on a fresh machine.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test bench fmu clean

install: $(STAMP)

# Pinned: requirements.lock is `pip freeze` of a working environment.
$(STAMP): requirements.lock pyproject.toml
	@command -v $(PY) >/dev/null 2>&1 || { echo "need $(PY)"; exit 2; }
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --disable-pip-version-check -r requirements.lock
	$(BIN)/pip install -q --disable-pip-version-check --no-deps -e .
	touch $(STAMP)

# The main job: identify RRT10 against the flexible ring reference cleat set (data/flexring,
# made by data/make_flexring_reference.py): 3 speeds x 2 loads, one fit of the ten couplings and
# the enveloping geometry in MF-Swift's dimensionless form (the cam height is left out: with the
# length it enters the cleat's response only as b_e / a_e^c_e, docs/results/recovery.md); the
# held-out 30 km/h, 4900 N test
# (data/flexring_holdout) is simulated with the result and reported, not fitted.
REF = data/flexring
GEOMETRY = ellips_length,ellips_order,ellips_shift,q_ra1
# each test from its settled lead-in (t < 0.15 s): the rigid ring has no rolling resistance
T = steady=0.15
demo: install
	$(BIN)/jaxtyre fit --model rrt10 --tyre frey_ps2 --rig fixed-axle --road cleat \
	    --measured $(REF)/cleat_10kmh_5778N.csv@speed=10,load=5778,$(T) \
	    --measured $(REF)/cleat_20kmh_5778N.csv@speed=20,load=5778,$(T) \
	    --measured $(REF)/cleat_40kmh_5778N.csv@speed=40,load=5778,$(T) \
	    --measured $(REF)/cleat_10kmh_4000N.csv@speed=10,load=4000,$(T) \
	    --measured $(REF)/cleat_20kmh_4000N.csv@speed=20,load=4000,$(T) \
	    --measured $(REF)/cleat_40kmh_4000N.csv@speed=40,load=4000,$(T) \
	    --validate data/flexring_holdout/cleat_30kmh_4900N.csv@speed=30,load=4900,$(T) \
	    --free k_x,c_x,k_z,c_z,k_theta,c_theta,k_vr,c_vr,k_cr,c_cr,$(GEOMETRY) --loss trace \
	    --population 32 --design 4 --generations 60 --std0 0.02 --restart-after 10 --refine-steps 0 \
	    --seed 0 --out out/demo
	@echo "wrote out/demo/fitted.toml, history.csv, summary.json, fit.png"

test: install
	$(BIN)/python -m pytest -n 2 --dist loadscope

bench: install
	$(BIN)/python benchmarks/run.py

# FMI 2.0 co-simulation FMU of the rigid ring (jaxtyre.models.rigid_ring.cosim behind pythonfmu): out/fmu/JaxtyreTyre.fmu.
# It carries the slave's source, not jaxtyre: the host needs Python 3.11 with jaxtyre installed.
fmu: install
	$(BIN)/python -m jaxtyre.fmu --out out/fmu

clean:
	rm -rf $(VENV) out .pytest_cache
