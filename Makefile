# jaxtyre: every target sets itself up on a fresh machine.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test bench clean

install: $(STAMP)

# Pinned: requirements.lock is `pip freeze` of a working environment.
$(STAMP): requirements.lock pyproject.toml
	@command -v $(PY) >/dev/null 2>&1 || { echo "need $(PY)"; exit 2; }
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --disable-pip-version-check -r requirements.lock
	$(BIN)/pip install -q --disable-pip-version-check --no-deps -e .
	touch $(STAMP)

# The main job: identify RRT10 on the bundled synthetic cleat test (data/make_synthetic.py).
demo: install
	$(BIN)/jaxtyre fit --measured data/synthetic_cleat_10kmh.csv --model rrt10 --tyre frey_ps2 \
	    --rig fixed-axle --road cleat --speed 10 --load 5778 \
	    --population 256 --generations 40 --refine-steps 100 --seed 0 --out out/demo
	@echo "wrote out/demo/fitted.toml, history.csv, summary.json, fit.png"

test: install
	$(BIN)/python -m pytest

bench: install
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf $(VENV) out .pytest_cache
