# The README's two commands do all set-up on a fresh machine:
#   make demo   the main job
#   make test   every test (cargo test and pytest), after the linters
# The virtual environments live in the repo (.venv, .venv-wheel, .venv-floor, .venv-rllib; ignored by git) and
# are reused by later runs. uv installs into all of them from one cache, hard-linking the files, so
# PyTorch (about 6 GB unpacked) is on disk once however many environments hold it: with pip's copies
# three environments did not fit on a CI machine's disk.

SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
UV := $(VENV)/bin/uv
DEPS := $(VENV)/.deps-installed
export PYO3_PYTHON := $(abspath $(PY))
export VIRTUAL_ENV := $(abspath $(VENV))

.PHONY: test demo build rust-test py-test stubtest lint bench clean-venv dist wheel-test floor-test \
	rllib-test floor-rllib-test postgres

# The wheel is tested in environments of its own (reused by later runs; the wheel itself is
# reinstalled every time): the newest versions uv resolves, and the floors of pyproject.toml.
WHEEL_VENV := .venv-wheel
FLOOR_VENV := .venv-floor
FLOORS := "gymnasium==1.1.0" "stable-baselines3==2.7.0" "numpy==2.0.0"
# Ray RLlib pins gymnasium 1.2.2: its tests run in an environment of their own
RLLIB_VENV := .venv-rllib
EXTRAS := train,optimal,dev,zoo,tune,benchmark
FLOOR_EXTRAS := train,optimal,dev

# The Python suite runs once per set of versions, against the installed wheel: the newest
# versions beside the floors and then RLlib's, side by side, one per core (each is a
# single-threaded pytest; their PostgreSQL servers take free ports; the floors take 7 minutes,
# RLlib's 2.5, the newest versions 10). Each suite's output comes whole when it ends (-O). The
# development environment holds the same newest versions as .venv-wheel, so its own pytest run
# (make py-test, for working on the source tree) is not repeated here; its stubs are checked.
test: lint rust-test stubtest
	$(MAKE) --no-print-directory -j2 -O wheel-test floor-rllib-test

# The tune tests start their own PostgreSQL server (Debian's postgresql package, installed here
# where it is missing) and fail rather than skip without it.
SUDO := $(if $(filter 0,$(shell id -u)),,sudo)
postgres:
	@if ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || command -v initdb >/dev/null; then :; \
	else echo "installing Debian's postgresql (for the tune tests)"; \
		$(SUDO) apt-get update -qq && $(SUDO) env DEBIAN_FRONTEND=noninteractive \
			apt-get install -y -qq --no-install-recommends postgresql >/dev/null; fi

# Trains PPO on the default config for 200k of its 400k steps (every seed of the benchmark
# reached 0.99 of the bound by then) and writes runs/demo/report.md (1.5 minutes here).
demo: build
	rm -rf runs/demo
	$(VENV)/bin/roller-racer train --algo ppo --run-name demo --total-timesteps 200000
	$(VENV)/bin/roller-racer compare runs/demo

$(PY):
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet "uv>=0.9,<1"

# First install: the package in editable mode with its train, optimal, dev, zoo, tune and benchmark extras (uv
# resolves them from pyproject.toml); this pulls PyTorch with SB3 (a minute or two, about 6 GB).
$(DEPS): pyproject.toml | $(PY)
	$(UV) pip install --quiet --python $(PY) "maturin>=1.9.4,<2"
	$(VENV)/bin/maturin develop --uv --release --extras $(EXTRAS)
	touch $(DEPS)

# Rebuild the extension in place, in release mode (cargo rebuilds only what changed).
build: $(DEPS)
	$(VENV)/bin/maturin develop --release --skip-install
	@# a version-specific extension left by a build before the abi3 one would shadow it
	rm -f python/roller_racer/_core.cpython-*.so

rust-test: $(DEPS)
	cargo test --workspace --release

stubtest: build
	$(PY) -m mypy.stubtest roller_racer._core

# the suite on the source tree (the editable install), for development
py-test: stubtest postgres
	ROLLER_RACER_REQUIRE_POSTGRES=1 ROLLER_RACER_REQUIRE_EXTRAS=$(EXTRAS) $(PY) -m pytest -q tests

lint: $(DEPS)
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets --release -- -D warnings
	$(VENV)/bin/ruff check python tests training
	$(VENV)/bin/ruff format --check python tests training
	$(PY) -m mypy

# The sdist, and one abi3 wheel (CPython >= 3.10) built from it, linked by zig against glibc
# 2.17 (manylinux2014, checked by auditwheel): the wheel every suite tests is the sdist's, so
# one build shows both (the sdist was once built into a second wheel: a third cold compile).
# The build reuses the checkout's target/ for the dependencies.
SDIST_BUILD := dist/sdist-build
dist: $(DEPS)
	rm -rf dist
	$(VENV)/bin/maturin sdist --out dist
	mkdir -p $(SDIST_BUILD) && tar -xzf dist/*.tar.gz -C $(SDIST_BUILD)
	cd $(SDIST_BUILD)/roller_racer-* && CARGO_TARGET_DIR="$(abspath target)" \
		PATH="$(abspath $(VENV))/bin:$$PATH" $(abspath $(VENV))/bin/maturin build --release \
		--zig --compatibility manylinux2014 -i $(abspath $(PY)) --out $(abspath dist)
	rm -rf $(SDIST_BUILD)
	$(VENV)/bin/auditwheel show dist/*.whl

# The test suite against the installed wheel, not the source tree (the check makes sure).
# A test that needs one of the extras the environment installs fails without it instead of
# skipping (ROLLER_RACER_REQUIRE_EXTRAS, tests/extras.py).
# $(1): the environment, $(2): its extras, $(3): pinned versions, $(4): the tests
define wheel_suite
	test -x $(1)/bin/python || $(UV) venv --quiet --python python3 $(1)
	$(UV) pip install --quiet --python $(1)/bin/python "$$(ls dist/*.whl)[$(2)]" pytest $(3)
	$(UV) pip install --quiet --python $(1)/bin/python --reinstall --no-deps dist/*.whl
	cd tests && ../$(1)/bin/python -c "import roller_racer, gymnasium, numpy; \
		assert 'site-packages' in roller_racer.__file__, roller_racer.__file__; \
		print('testing', roller_racer.__file__, 'gymnasium', gymnasium.__version__, \
		'numpy', numpy.__version__)"
	ROLLER_RACER_REQUIRE_POSTGRES=1 ROLLER_RACER_REQUIRE_EXTRAS=$(2) \
		$(1)/bin/python -m pytest -q -p no:cacheprovider --durations=15 $(4)
endef

# the newest versions, every extra but rllib
wheel-test: dist postgres
	$(call wheel_suite,$(WHEEL_VENV),$(EXTRAS),,tests)

# the floors of the core and train dependencies (the zoo and tune tests skip: no extras)
floor-test: dist
	$(call wheel_suite,$(FLOOR_VENV),$(FLOOR_EXTRAS),$(FLOORS),tests)

# RLlib's tests and the env's, on the gymnasium Ray pins
RLLIB_TESTS := tests/test_rllib.py tests/test_env.py
rllib-test: dist
	$(call wheel_suite,$(RLLIB_VENV),rllib,,$(RLLIB_TESTS))

# make test's second lane: the floors, then RLlib's suite (on the same dist)
floor-rllib-test: floor-test
	$(call wheel_suite,$(RLLIB_VENV),rllib,,$(RLLIB_TESTS))

bench: build
	cargo bench -p roller-racer --bench batch_step

clean-venv:
	rm -rf $(VENV) $(WHEEL_VENV) $(FLOOR_VENV) $(RLLIB_VENV)
