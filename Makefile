# daaam — `make demo` runs the pipeline on the embedded default input, `make test` runs the tests.
# Both install what they need first (a .venv in this folder).
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CACHE := $(CURDIR)/.cache
export HF_HUB_OFFLINE := 1
export TRANSFORMERS_OFFLINE := 1
export HF_HOME := $(CACHE)/hf
export MPLCONFIGDIR := $(CACHE)/matplotlib
export MESA_SHADER_CACHE_DIR := $(CACHE)/mesa
export XDG_CACHE_HOME := $(CACHE)/xdg
export OPENBLAS_NUM_THREADS := 1
export OMP_NUM_THREADS := 1
export MKL_NUM_THREADS := 1
DEMO_OUT ?= demo_out
# model weights are never part of the repository: use the shared folder beside the checkout when it
# exists (`daaam models list` says where each file is looked up)
ifneq ($(wildcard ../shared/models/.),)
export DAAAM_MODEL_DIR ?= $(abspath ../shared/models)
endif

.PHONY: install test demo bench lint clean sweep

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	$(BIN)/python -c "import open3d, gtsam, rosbags, pyarrow" 
	touch $(STAMP)

test: install
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

demo: install
	bash scripts/demo.sh $(DEMO_OUT)

# make sweep SWEEP=configs/sweeps/sim_small.yaml [J=2] [OUT=sweeps/NAME]: a dataset × config sweep
sweep: install
	@test -n "$(SWEEP)" || { echo "usage: make sweep SWEEP=configs/sweeps/FILE.yaml [J=n] [OUT=DIR]"; exit 2; }
	$(BIN)/daaam sweep $(SWEEP) --out $(or $(OUT),sweeps/$(basename $(notdir $(SWEEP)))) -j $(or $(J),1)

bench: install
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

lint: install
	$(BIN)/ruff check daaam_cli tests benchmarks

clean:
	rm -rf $(VENV) $(CACHE) $(DEMO_OUT)
