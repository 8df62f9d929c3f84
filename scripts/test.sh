#!/usr/bin/env bash
# The whole test suite, exactly what CI runs (.ci/run calls this): setup, formatting, lints,
# Rust tests (nextest), Python lint and tests, end-to-end tests across processes (tests/).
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
.venv/bin/ruff check python-sim tests deploy scripts services/pyikinqp examples
.venv/bin/ruff format --check python-sim tests deploy scripts services/pyikinqp examples
echo "test: the README's and docs/results.md's results are what results/ says"
.venv/bin/python scripts/results.py --check
echo "test: the shipped conditions stand where results/calibration put them"
.venv/bin/python scripts/calibrate.py --check
echo "test: pytest (python-sim)"
IKQ_CORRECTOR_BIN="${CARGO_TARGET_DIR:-$PWD/target}/debug/ikq-corrector" .venv/bin/python -m pytest \
  python-sim/tests --ignore=python-sim/tests/test_rerun_bridge.py
echo "test: pytest (the rerun bridge, in .venv-viz)"
.venv-viz/bin/python -m pytest python-sim/tests/test_rerun_bridge.py
echo "test: pytest (end to end, across processes; zenohd and the compose stack on Docker)"
if [[ "${IKQ_SKIP_DOCKER:-0}" != "1" ]] && ! command -v debootstrap >/dev/null 2>&1; then
  # the images' base (deploy/images/build.sh)
  apt-get install -y -q debootstrap > /dev/null || { apt-get update -q > /dev/null && apt-get install -y -q debootstrap > /dev/null; }
fi
.venv/bin/python -m pytest tests -q
echo "test: all passed"
