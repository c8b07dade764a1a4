//! The roller-racer kernel's benchmarks (`cargo bench -p roller-racer-bench`) and a stepping
//! loop for profilers (`cargo run --release -p roller-racer-bench --example step_loop`). The
//! library itself is empty: the crate exists so that the core's tests do not build criterion.
