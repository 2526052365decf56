# f2f: the two commands of the README, and a few more.
#   make demo   -- set up everything, then generate a small dataset, print Table I, draw a picture
#   make test   -- set up everything, then run the test suite
#   make regress -- the regression suite against the committed baseline (fails on a regression)
#   make bless  -- re-bless that baseline after an intended change (then commit it)
#   make test-latest -- maintainers: the suite against the newest releases (no constraints), in .venv-latest
#   make constraints -- maintainers: refresh constraints.txt from a passing unconstrained venv
# Set-up is a virtual environment in .venv with a CPU build of torch (no multi-GB CUDA download),
# every package at the exact version in constraints.txt (the versions CI tested).
# GPU users: make TORCH_SPEC="torch==2.13.0" TORCH_INDEX=https://download.pytorch.org/whl/cu128 ...

PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
TORCH_INDEX ?=
BIN := $(VENV)/bin
export MUJOCO_GL ?= egl

CONSTRAINTS ?= constraints.txt
EXTRAS ?= test,dev,ray,gym,dmc,hf,lerobot
# The reference ImageNet-C implementation the fault tests compare with, without its
# opencv-python requirement (opencv-python-headless already provides cv2).
REFERENCE_SPEC ?= imagecorruptions==1.1.2

.PHONY: setup demo test lint bench clean test-latest constraints regress bless

$(BIN)/.f2f-installed: pyproject.toml $(CONSTRAINTS)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q $(if $(CONSTRAINTS),-c $(CONSTRAINTS)) "$(TORCH_SPEC)" $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX))
	$(BIN)/python -m pip install -q $(if $(CONSTRAINTS),-c $(CONSTRAINTS)) -e ".[$(EXTRAS)]"
	$(if $(findstring test,$(EXTRAS)),$(BIN)/python -m pip install -q --no-deps "$(REFERENCE_SPEC)")
	touch $@

setup: $(BIN)/.f2f-installed

demo: setup
	mkdir -p out
	$(BIN)/f2f view --scene panda --seed 0 --out out/panda_seed0.png
	$(BIN)/f2f generate --scene panda --preset combination --n 40 --seed 0 --out out/demo_combination.h5
	$(BIN)/f2f validate out/demo_combination.h5
	$(BIN)/f2f bench table1 out/demo_combination.h5 --plot out/demo_table1.png

test: setup
	$(BIN)/python -m pytest -q

lint: setup
	$(BIN)/ruff check .
	$(BIN)/mypy

bench: setup
	$(BIN)/f2f bench episode
	$(BIN)/f2f bench faults

# The default regress suite against the baseline blessed on this project's CI renderer (llvmpipe).
REGRESS_BASELINE ?= bench/regress/baselines/default-llvmpipe.json
REGRESS_WORKERS ?= 2

regress: setup
	mkdir -p out
	$(BIN)/f2f regress run --baseline $(REGRESS_BASELINE) --workers $(REGRESS_WORKERS) \
		--out out/regress.json --junit out/regress.xml --no-progress

bless: setup
	$(BIN)/f2f regress bless --out $(REGRESS_BASELINE) --workers $(REGRESS_WORKERS)

# The newest releases inside pyproject's ranges, without constraints: catches the next upstream
# break before it reaches users. Not part of .ci/run.
test-latest:
	$(MAKE) test VENV=.venv-latest CONSTRAINTS=

# Refresh constraints.txt: the suite must pass in a fresh unconstrained venv first.
constraints: test-latest
	{ head -n 2 constraints.txt; .venv-latest/bin/python -m pip freeze --exclude-editable | grep -v '^#' | sed -E 's/^(torch==[0-9.]+)\+.*/\1/'; } > constraints.txt.new
	mv constraints.txt.new constraints.txt

clean:
	rm -rf out .pytest_cache .mypy_cache .ruff_cache
