# f2f: the two commands of the README, and a few more.
#   make demo   -- set up everything, then generate a small dataset, print Table I, draw a picture
#   make test   -- set up everything, then run the test suite
# Set-up is a virtual environment in .venv with a CPU build of torch (no multi-GB CUDA download).
# GPU users: make TORCH_SPEC="torch==2.13.0" TORCH_INDEX=https://download.pytorch.org/whl/cu128 ...

PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
TORCH_INDEX ?=
BIN := $(VENV)/bin
export MUJOCO_GL ?= egl

.PHONY: setup demo test lint bench clean

$(BIN)/.f2f-installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q "$(TORCH_SPEC)" $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX))
	$(BIN)/python -m pip install -q -e ".[test,dev,ray]"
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

clean:
	rm -rf out .pytest_cache .mypy_cache .ruff_cache
