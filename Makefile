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
# Python caches the bytecode of what it imports (__pycache__) unless PYTHONDONTWRITEBYTECODE
# is set, as it is on machines like this one. Then every process compiles the ~3000 modules
# that torch, SB3 and gymnasium bring again (5 s a process on the EPYC), and the suites start
# many: the CLI's, the benchmark's and Optuna's workers, Ray's. uv installs
# no bytecode of its own (its --compile-bytecode would compile all 14k files of each
# environment), so the cache is what the first import writes.
unexport PYTHONDONTWRITEBYTECODE

.PHONY: test demo build rust-test py-test stubtest lint rust-lint py-lint bench clean-venv dist \
	wheel-test floor-test rllib-test newest-lane older-lane newest-env rust-checks linted-dist \
	postgres

# The wheel is tested in environments of its own (reused by later runs; the wheel itself is
# reinstalled every time): the newest versions uv resolves, and the floors of pyproject.toml.
WHEEL_VENV := .venv-wheel
FLOOR_VENV := .venv-floor
FLOORS := "gymnasium==1.1.0" "stable-baselines3==2.7.0" "numpy==2.0.0"
# Ray RLlib pins gymnasium 1.2.2: its tests run in an environment of their own
RLLIB_VENV := .venv-rllib
EXTRAS := train,optimal,dev,zoo,tune,benchmark,sbx
FLOOR_EXTRAS := train,optimal,dev

# The Python suite runs once per set of versions, against the installed wheel. Two lanes run
# side by side, one per core (each pytest is single-threaded; their PostgreSQL servers take
# free ports). The first: the Python linters, the wheel (built from the sdist), then the
# newest versions' suite, which checks the wheel's stubs first. The second: cargo fmt, clippy
# and cargo test, which need no wheel and so run beside the first lane's set-up, then the
# floors' suite and RLlib's, then one file of the newest versions' suite (NEWEST_SHARD).
# Each lane's output comes whole when it ends (-O). The development environment holds the
# same newest versions as .venv-wheel, so its own pytest run (make py-test, for working on
# the source tree) is not part of make test, and make test builds no extension in place.
test: $(DEPS)
	$(MAKE) --no-print-directory -j2 -O newest-lane older-lane

# The tune tests start their own PostgreSQL server (Debian's postgresql package, installed here
# where it is missing) and fail rather than skip without it.
SUDO := $(if $(filter 0,$(shell id -u)),,sudo)
postgres:
	@if ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || command -v initdb >/dev/null; then :; \
	else echo "installing Debian's postgresql (for the tune tests)"; \
		$(SUDO) apt-get update -qq && $(SUDO) env DEBIAN_FRONTEND=noninteractive \
			apt-get install -y -qq --no-install-recommends postgresql >/dev/null; fi

# Trains PPO on the default config for 200k of its 400k steps (every seed of the benchmark
# reached 0.99 of the bound by then) and writes runs/demo/report.md (3 minutes here after a
# clean clone's make test, the extension's build included).
demo: build
	rm -rf runs/demo
	$(VENV)/bin/roller-racer train --algo ppo --run-name demo --total-timesteps 200000
	$(VENV)/bin/roller-racer compare runs/demo

$(PY):
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet "uv>=0.9,<1"

# First install: the dependencies of the package and of its train, optimal, dev, zoo, tune,
# benchmark and sbx extras, as uv resolves them from pyproject.toml; this pulls PyTorch with SB3 (a
# minute or two, about 6 GB). The package itself comes with the first build.
comma := ,
$(DEPS): pyproject.toml | $(PY)
	$(UV) pip install --quiet --python $(PY) "maturin>=1.9.4,<2" -r pyproject.toml \
		$(foreach e,$(subst $(comma), ,$(EXTRAS)),--extra $(e))
	touch $(DEPS)

# Build the extension in place, in release mode (cargo rebuilds only what changed), and
# install the package in editable mode (its dependencies are there already).
build: $(DEPS)
	$(VENV)/bin/maturin develop --uv --release
	@# a version-specific extension left by a build before the abi3 one would shadow it
	rm -f python/roller_racer/_core.cpython-*.so

# The core's tests (the bindings crate has none: the Python suites test it), in the
# test-release profile of Cargo.toml: release's optimisation without its link-time one
CARGO_TEST := cargo test -p roller-racer --profile test-release
rust-test: $(DEPS)
	$(CARGO_TEST)

stubtest: build
	$(PY) -m mypy.stubtest roller_racer._core

# the suite on the source tree (the editable install), for development
py-test: stubtest postgres
	ROLLER_RACER_REQUIRE_POSTGRES=1 ROLLER_RACER_REQUIRE_EXTRAS=$(EXTRAS) $(PY) -m pytest -q tests

lint: rust-lint py-lint

rust-lint: $(DEPS)
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets --release -- -D warnings

py-lint: $(DEPS)
	$(VENV)/bin/ruff check python tests training experiments
	$(VENV)/bin/ruff format --check python tests training experiments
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
# Each suite's PyTorch runs one thread (OMP_NUM_THREADS): two suites side by side with two
# threads each on two cores spin against each other (the four equivariance tests of
# test_policies, run twice at once: 58 s with torch's default threads, 12 s with one).
# $(1): the environment, $(2): its extras, $(3): pinned versions, $(4): if not empty, check
# the installed wheel's stubs too
define wheel_env
	test -x $(1)/bin/python || $(UV) venv --quiet --python python3 $(1)
	$(UV) pip install --quiet --python $(1)/bin/python "$$(ls dist/*.whl)[$(2)]" pytest $(3)
	$(UV) pip install --quiet --python $(1)/bin/python --reinstall --no-deps dist/*.whl
	cd tests && ../$(1)/bin/python -c "import roller_racer, gymnasium, numpy; \
		assert 'site-packages' in roller_racer.__file__, roller_racer.__file__; \
		print('testing', roller_racer.__file__, 'gymnasium', gymnasium.__version__, \
		'numpy', numpy.__version__)"
	$(if $(4),cd tests && ../$(1)/bin/python -m mypy.stubtest roller_racer._core)
endef
# $(1): the environment (set up by wheel_env), $(2): its extras, $(3): the tests
define run_suite
	ROLLER_RACER_REQUIRE_POSTGRES=1 ROLLER_RACER_REQUIRE_EXTRAS=$(2) OMP_NUM_THREADS=1 \
		$(1)/bin/python -m pytest -q -p no:cacheprovider --durations=15 $(3)
endef
define wheel_suite
	$(call wheel_env,$(1),$(2),$(3),$(5))
	$(call run_suite,$(1),$(2),$(4))
endef

# the newest versions, every extra but rllib
wheel-test: dist postgres
	$(call wheel_suite,$(WHEEL_VENV),$(EXTRAS),,tests)

# the floors of the core and train dependencies (the zoo and tune tests skip: no extras)
floor-test: dist
	$(call wheel_suite,$(FLOOR_VENV),$(FLOOR_EXTRAS),$(FLOORS),tests)

# RLlib's tests, the Ray cluster's and the env's, on the gymnasium Ray pins; the environment
# that has Ray has what a benchmark run and a tuning worker need too (one cluster runs all)
RLLIB_TESTS := tests/test_rllib.py tests/test_ray_cluster.py tests/test_env.py
RAY_EXTRAS := rllib,train,benchmark,tune
rllib-test: dist postgres
	$(call wheel_suite,$(RLLIB_VENV),$(RAY_EXTRAS),,$(RLLIB_TESTS))

# make test's two lanes, on the wheel make test has built (each suite's own target would
# build it again). The wheel waits for the linters (a lint error stops make test before the
# long part); the Rust checks need no wheel and run beside the linters and its build. The
# newest versions' suite is the longest, so one file of it (NEWEST_SHARD) runs in the
# second lane, after the floors' and RLlib's suites, in the same environment: every test
# runs once against the newest versions, and the two lanes end at about the same time.
NEWEST_SHARD := tests/test_sbx.py
linted-dist: py-lint
	$(MAKE) --no-print-directory dist
newest-env: linted-dist
	$(call wheel_env,$(WHEEL_VENV),$(EXTRAS),,stubs)
newest-lane: newest-env postgres
	$(call run_suite,$(WHEEL_VENV),$(EXTRAS),tests --ignore=$(NEWEST_SHARD))
older-lane: rust-checks linted-dist postgres newest-env
	$(call wheel_suite,$(FLOOR_VENV),$(FLOOR_EXTRAS),$(FLOORS),tests)
	$(call wheel_suite,$(RLLIB_VENV),$(RAY_EXTRAS),,$(RLLIB_TESTS))
	$(call run_suite,$(WHEEL_VENV),$(EXTRAS),$(NEWEST_SHARD))
# (cargo is not given the jobserver of make -j2: it would warn that it cannot open it; it runs
# at a lower priority than the wheel's build, which the first lane waits for)
rust-checks: $(DEPS)
	cargo fmt --all -- --check
	MAKEFLAGS= nice -n 10 cargo clippy --workspace --all-targets --release -- -D warnings
	MAKEFLAGS= nice -n 10 $(CARGO_TEST)

bench: build
	cargo bench -p roller-racer-bench --bench batch_step

clean-venv:
	rm -rf $(VENV) $(WHEEL_VENV) $(FLOOR_VENV) $(RLLIB_VENV)
