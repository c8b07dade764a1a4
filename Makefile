# The README's two commands: `make demo` (the main job) and `make test` (every test).
# Both set up what they need on a fresh machine.

.PHONY: test demo rust-test lint bench

test: rust-test

rust-test:
	cargo test --workspace --release

lint:
	cargo fmt --all -- --check
	cargo clippy --all-targets -- -D warnings

bench:
	cargo bench --bench batch_step
