# The README's two commands do all set-up on a fresh machine:
#   make demo   the main job
#   make test   every test (cargo test and pytest), after the linters
# The virtual environment lives in .venv (ignored by git) and is reused by later runs.

SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
DEPS := $(VENV)/.deps-installed
export PYO3_PYTHON := $(abspath $(PY))
export VIRTUAL_ENV := $(abspath $(VENV))

.PHONY: test demo build rust-test py-test lint bench clean-venv

test: lint rust-test py-test

# Trains PPO on the default config and writes runs/demo/report.md (about 3 minutes here).
demo: build
	rm -rf runs/demo
	$(VENV)/bin/roller-racer train --algo ppo --run-name demo
	$(VENV)/bin/roller-racer compare runs/demo

$(PY):
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# First install: the package in editable mode with its train, optimal and dev extras (pip resolves
# them from pyproject.toml); this pulls PyTorch with SB3 (a few minutes, about 6 GB).
$(DEPS): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet "maturin>=1.9.4,<2"
	$(VENV)/bin/maturin develop --release --extras train,optimal,dev
	touch $(DEPS)

# Rebuild the extension in place, in release mode (cargo rebuilds only what changed).
build: $(DEPS)
	$(VENV)/bin/maturin develop --release --skip-install

rust-test: $(DEPS)
	cargo test --workspace --release

py-test: build
	$(PY) -m mypy.stubtest roller_racer._core
	$(PY) -m pytest -q tests

lint: $(DEPS)
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets --release -- -D warnings
	$(VENV)/bin/ruff check python tests training
	$(VENV)/bin/ruff format --check python tests training

bench: build
	cargo bench -p roller-racer --bench batch_step

clean-venv:
	rm -rf $(VENV)
