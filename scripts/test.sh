#!/usr/bin/env bash
# The whole test suite, exactly what CI runs (.ci/run calls this): setup, formatting, lints,
# Rust tests (nextest), Python lint and tests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL="${MUJOCO_GL:-egl}"

echo "test: cargo fmt --check"
cargo fmt --all -- --check
echo "test: cargo clippy"
cargo clippy --quiet --workspace --all-targets -- -D warnings
echo "test: Rust tests"
if cargo nextest --version >/dev/null 2>&1; then
  cargo nextest run --workspace --no-fail-fast
else
  cargo test --workspace --no-fail-fast
fi
echo "test: ruff"
.venv/bin/ruff check python-sim
.venv/bin/ruff format --check python-sim
echo "test: pytest"
IKQ_CORRECTOR_BIN="${CARGO_TARGET_DIR:-$PWD/target}/debug/ikq-corrector" .venv/bin/python -m pytest python-sim/tests
echo "test: all passed"
